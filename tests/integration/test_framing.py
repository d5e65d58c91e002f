"""A newcomer's `hbao-wgpu render mesh` frames what they mean and shows visible,
plausible AO whatever the mesh's units (hbao_wgpu/framing.py: frame_bounds, the
relative radius default; the CLI and batch use both)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.cli import main
from hbao_wgpu.framing import SCENE_RADIUS_FRACTION, bounding_radius, frame_bounds

SIZE = ["--width", "64", "--height", "64"]


def _plate(cells: int = 1) -> trimesh.Trimesh:
    """A 20 x 20 plate at y = 0: two triangles, or cells x cells squares (the hard case:
    more vertices than the object)."""
    v = np.array([[-10, 0, -10], [10, 0, -10], [10, 0, 10], [-10, 0, 10.0]])
    f = np.array([[0, 2, 1], [0, 3, 2]])
    if cells > 1:
        v, f = trimesh.remesh.subdivide_to_size(v, f, max_edge=20.0 / cells)
    return trimesh.Trimesh(v, f, process=False)


def _snowman(height: float = 0.15) -> trimesh.Trimesh:
    """A bunny stand-in 0.15 tall resting on y = 0: three stacked spheres (creases where
    they meet, as a scanned figure has), its lowest vertex exactly at the origin."""
    parts = []
    for r, y, x in ((0.3, 0.3, 0.0), (0.22, 0.78, 0.0), (0.14, 1.1, 0.05)):
        s = trimesh.creation.icosphere(3, radius=r * height / 1.24)
        s.apply_translation((x * height, y * height / 1.24, 0.0))
        parts.append(s)
    m = trimesh.util.concatenate(parts)
    m.apply_translation((0, -m.bounds[0, 1], 0))
    return m


def _render(tmp_path, name, mesh, *flags):
    """(AO, G-buffer) of `hbao-wgpu render` on `mesh`, written to a PLY."""
    path = tmp_path / f"{name}.ply"
    mesh.export(path)
    ao, gb = tmp_path / f"{name}.npy", tmp_path / f"{name}.g.npy"
    out = ["--out", str(tmp_path / f"{name}.png"), "--npy", str(ao), "--npy-gbuffer", str(gb)]
    assert main(["render", str(path), *out, *SIZE, *flags]) == 0
    return np.load(ao), np.load(gb)


def _fg(g):
    return np.sum(g[..., :3] ** 2, -1) > 0


# ---------------------------------------------------------------- the framing rule


@pytest.mark.parametrize("cells", [1, 100])
def test_a_large_flat_plate_is_left_out_of_the_framed_box(cells):
    """With the plate (two triangles or 20000) the box of the whole mesh is 20 x 20; the
    framed box is the object's, also when the object touches the plate at a vertex
    (the snowman's lowest vertex is the fine plate's centre vertex) and when every
    triangle has its own vertices (an STL)."""
    obj = _snowman()
    both = trimesh.util.concatenate([obj, _plate(cells)])
    np.testing.assert_array_equal(frame_bounds(both), obj.bounds)
    stl = trimesh.Trimesh(
        both.vertices[both.faces].reshape(-1, 3), np.arange(3 * len(both.faces)).reshape(-1, 3), process=False
    )
    np.testing.assert_array_equal(frame_bounds(hb.to_soup(stl)), obj.bounds)


def test_grounds_that_are_not_left_out():
    """The demo (a floor about as large as what stands on it), a thick slab (not flat)
    and a plate alone are framed whole."""
    demo = hb.demo_scene()
    np.testing.assert_array_equal(frame_bounds(demo), demo.bounds)
    slab = trimesh.creation.box(extents=(20, 5, 20))
    slab.apply_translation((0, -2.5, 0))
    both = trimesh.util.concatenate([_snowman(), slab])
    np.testing.assert_array_equal(frame_bounds(both), both.bounds)
    np.testing.assert_array_equal(frame_bounds(_plate(3)), _plate(3).bounds)


# ---------------------------------------------------------------- the CLI's picture

# Bands: the mean AO on the object's pixels at the default fraction was 0.87-0.93 on
# these scenes at 128 x 128 (framing.SCENE_RADIUS_FRACTION); at a fixed 0.5 view units
# the millimetre demo measured 1.00 (no AO) and the kilometre one far darker.
AO_BAND = (0.5, 0.95)
MIN_COVERAGE = 0.03  # the object on at least 3% of the image (a 20 x 20 plate framed: 0.1%)


@pytest.mark.parametrize("cells", [1, 100])
def test_object_on_a_large_plate_is_framed_with_visible_ao(renderer, tmp_path, cells):
    """`render bunny_on_plate.ply`: the object fills a sensible share of the image (the
    whole plate was framed before, the object a few pixels) and its AO is visible but
    not saturated.  The object's pixels: those the object covers when rendered alone
    where that picture and this one see the same surface."""
    ao, g = _render(tmp_path, "both", trimesh.util.concatenate([_snowman(), _plate(cells)]))
    _, g_alone = _render(tmp_path, "alone", _snowman())
    # the object's pixels: the same surface (depth) in both pictures
    obj = _fg(g_alone) & (np.abs(g[..., 3] - g_alone[..., 3]) <= 1e-6)
    assert obj.mean() >= MIN_COVERAGE, obj.mean()
    assert AO_BAND[0] <= ao[obj].mean() <= AO_BAND[1], ao[obj].mean()
    assert ao[obj].min() < 0.8  # the creases and the contact are drawn


@pytest.mark.parametrize("scale", [1e3, 1e-3])
def test_a_mesh_in_any_units_looks_the_same(renderer, tmp_path, scale):
    """The demo scene as a mesh file in millimetres (x 1000) and in kilometres (x 1e-3):
    the picture is the one in metres (camera and radius follow the framed box), and its
    AO is in the band.  With the fixed 0.5 view-unit radius of before, the millimetre
    scene had no AO and the kilometre one was all dark."""
    base, g = _render(tmp_path, "m", hb.demo_scene())
    scaled = hb.demo_scene()
    scaled.apply_scale(scale)
    ao, g2 = _render(tmp_path, "scaled", scaled)
    fg = _fg(g)
    assert fg.mean() >= MIN_COVERAGE and np.array_equal(fg, _fg(g2))
    assert AO_BAND[0] <= ao[fg].mean() <= AO_BAND[1], ao[fg].mean()
    # float32 view positions round differently at other scales: measured max |diff| 2.6e-5
    np.testing.assert_allclose(ao, base, atol=1e-3)


# ---------------------------------------------------------------- the radius rule


def _radius(text: str) -> float:
    return float(re.search(r"AO radius: ([0-9.e+-]+) view units", text).group(1))


@pytest.mark.parametrize(
    "flags, expect",
    [
        ([], SCENE_RADIUS_FRACTION),  # no --radius: a fraction of the framed box
        (["--radius", "0.02"], None),  # --radius alone: view units, as always
        (["--radius", "0.2", "--radius-unit", "scene"], 0.2),
        (["--radius-unit", "scene"], SCENE_RADIUS_FRACTION),
        (["--radius-unit", "view"], None),  # Settings' default radius, 0.5 view units
    ],
)
def test_radius_rule(renderer, tmp_path, capsys, flags, expect):
    """The radius used follows the rule of docs/scenefile.md ("Radius"), and a 'scene'
    radius is a fraction of the framed box (the object's), not of the 20 x 20 plate."""
    obj = _snowman()
    _render(tmp_path, "r", trimesh.util.concatenate([obj, _plate()]), *flags)
    used = _radius(capsys.readouterr().out)
    view = {"--radius": 0.02}.get(flags[0] if flags else None, 0.5)
    want = expect * bounding_radius(obj.bounds) if expect is not None else view
    assert math.isclose(used, want, rel_tol=1e-3), (used, want)  # printed to 4 significant digits


def test_radius_unit_is_a_cli_flag(capsys):
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    text = capsys.readouterr().out
    assert "--radius-unit" in text and "--radius-unit scene" in text


def test_demo_keeps_its_radius(renderer, tmp_path, capsys):
    """`hbao-wgpu render` (the demo) still uses 0.5 view units: the same picture as before."""
    out = ["--out", str(tmp_path / "d.png"), "--npy", str(tmp_path / "d.npy"), "--width", "32", "--height", "32"]
    assert main(["render", *out]) == 0
    assert _radius(capsys.readouterr().out) == 0.5
    expect = renderer.render(hb.demo_scene(), hb.demo_camera(32, 32), hb.Settings()).ao
    np.testing.assert_array_equal(np.load(tmp_path / "d.npy"), expect)


# ---------------------------------------------------------------- the batch


def test_batch_frames_and_records_the_radius(renderer, tmp_path):
    """`hbao-wgpu batch` on an object on a plate: its orbit camera looks at the object's
    box from 2.5 of its bounding radii, and each record holds the absolute radius used
    (the default fraction of the object's bounding radius)."""
    obj = _snowman()
    mesh = tmp_path / "in" / "plate.ply"
    mesh.parent.mkdir()
    trimesh.util.concatenate([obj, _plate(20)]).export(mesh)
    out = tmp_path / "out"
    argv = ["batch", str(mesh), "--out", str(out), "--views", "2", "--width", "16", "--height", "16", "--quiet"]
    assert main(argv) == 0
    recs = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    r_obj = bounding_radius(obj.bounds)
    assert len(recs) == 2
    for rec in recs:
        # the PLY holds float32 vertices: relative differences of about 1e-7
        assert math.isclose(rec["radius"], SCENE_RADIUS_FRACTION * r_obj, rel_tol=1e-5)
        np.testing.assert_allclose(rec["view"]["target"], obj.bounds.mean(0), atol=1e-7)
        dist = np.linalg.norm(np.subtract(rec["view"]["eye"], rec["view"]["target"]))
        assert math.isclose(dist, 2.5 * r_obj, rel_tol=1e-5)
