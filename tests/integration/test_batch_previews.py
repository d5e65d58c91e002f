"""The contact sheet's shaded previews and the flags of items whose picture is empty
or open (hbao_wgpu/batch/sheet.py: preview, picture_facts)."""

from __future__ import annotations

import io
import json

import imageio.v3 as iio
import numpy as np
import pytest
import trimesh

from hbao_wgpu import Camera, Settings
from hbao_wgpu.batch import MANIFEST, OrbitViews, read_manifest, run_batch
from hbao_wgpu.batch.report import report_summary
from hbao_wgpu.batch.sheet import (
    FLAG_EMPTY,
    FLAG_OPEN,
    INDEX,
    MIN_COVERED,
    OCCLUDED_AO,
    PREVIEWS,
    picture_facts,
)
from hbao_wgpu.scene import to_soup
from hbao_wgpu.shade import shade

SIZE = 32


def _gbuffer(mask: np.ndarray) -> np.ndarray:
    g = np.zeros((*mask.shape, 4), np.float32)
    g[mask, 2] = 1.0  # a normal facing the camera where there is a surface
    return g


def test_picture_facts_flag_empty_and_open_frames():
    mask = np.zeros((40, 50), bool)
    ao = np.ones(mask.shape, np.float32)
    assert picture_facts(ao, _gbuffer(mask)) == {"covered": 0.0, "occluded": 0.0, "flags": [FLAG_EMPTY]}
    mask[10:30, 10:40] = True  # an object, all of it open
    facts = picture_facts(ao, _gbuffer(mask))
    assert facts["covered"] == pytest.approx(600 / 2000) and facts["flags"] == [FLAG_OPEN]
    ao[20, 20] = OCCLUDED_AO - 0.01  # one occluded pixel in 600: above the 1e-3 share
    assert picture_facts(ao, _gbuffer(mask))["flags"] == []
    ao[~mask] = 0.0  # background AO is never counted
    ao[20, 20] = 1.0
    assert picture_facts(ao, _gbuffer(mask))["flags"] == [FLAG_OPEN]
    tiny = np.zeros((100, 100), bool)
    tiny[0, :5] = True  # a sliver: 5 pixels in 10 000, under MIN_COVERED
    assert 5 / 1e4 < MIN_COVERED and picture_facts(np.zeros((100, 100)), _gbuffer(tiny))["flags"] == [FLAG_EMPTY]


def test_batch_previews_are_shaded_and_odd_items_are_flagged(renderer, tmp_path):
    scene = trimesh.creation.box((3, 0.1, 3))
    ball = trimesh.creation.icosphere(radius=0.5)
    ball.apply_translation((0, 0.55, 0))
    trimesh.util.concatenate([scene, ball]).export(tmp_path / "ball_on_floor.ply")
    trimesh.creation.icosphere(radius=0.5).export(tmp_path / "lone_ball.ply")
    views = [{"azimuth": 30, "elevation": 30}, {"eye": [0, 0, 6], "target": [0, 0, 12]}]  # the second looks away
    out = tmp_path / "out"
    s = run_batch(str(tmp_path), views, out, width=SIZE, height=SIZE, renderer=renderer, quiet=True)
    assert (s["ok"], s["total"]) == (4, 4)
    flags = {f["id"]: f["flags"] for f in s["flagged_items"]}
    assert flags == {
        "ball_on_floor_v001": [FLAG_EMPTY],
        "lone_ball_v000": [FLAG_OPEN],  # a convex object occludes nothing
        "lone_ball_v001": [FLAG_EMPTY],
    }
    assert s["flagged"] == 3 and json.loads((out / "summary.json").read_text())["flagged"] == 3
    recs = read_manifest(str(out / MANIFEST))
    r = recs["ball_on_floor_v000"]
    assert r["picture"]["flags"] == [] and r["picture"]["covered"] > 0.2
    # The preview is the item's AO times the --shade light, from the same render.
    ref = renderer.render(to_soup(r["mesh"]), Camera(**r["view"]), Settings(radius=r["radius"]), intermediates=True)
    expect = np.round(shade(ref.ao, ref.gbuffer) * 255).astype(np.uint8)
    preview = iio.imread(out / PREVIEWS / "ball_on_floor_v000.png")
    assert np.array_equal(preview, expect)
    assert not np.array_equal(preview, iio.imread(out / r["outputs"]["png"]))  # not the AO alone
    page = (out / INDEX).read_text()
    assert page.count('class="ok flagged"') == 3 and "flagged: 2 object out of frame, 1 no occlusion" in page
    said = io.StringIO()
    assert report_summary(s, out=said, err=io.StringIO()) == 0
    assert "flagged: 3 item(s)" in said.getvalue() and "ball_on_floor_v001 (object out of frame)" in said.getvalue()


def test_run_batch_takes_the_clis_default_radius(renderer, tmp_path):
    """No settings: half the framed bounding radius, whatever the mesh's units."""
    for name, scale in (("mm", 1e-3), ("km", 1e3)):
        m = trimesh.creation.box((2, 1, 1))
        m.apply_scale(scale)
        m.export(tmp_path / f"{name}.ply")
    s = run_batch(str(tmp_path), OrbitViews(1), tmp_path / "out", width=16, height=16, renderer=renderer, quiet=True)
    assert s["ok"] == 2
    recs = read_manifest(str(tmp_path / "out" / MANIFEST))
    half = 0.5 * np.linalg.norm([2, 1, 1]) / 2
    assert recs["mm_v000"]["radius"] == pytest.approx(half * 1e-3, rel=1e-6)
    assert recs["km_v000"]["radius"] == pytest.approx(half * 1e3, rel=1e-6)
