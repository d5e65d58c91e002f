"""Settings.guard_band on the GPU: the band changes nothing where nothing lies near the
edges (bit for bit where the padded projection is exact), it lets occluders beyond the
edge count (frustum culling included), the twin mirrors it, a G-buffer or texture from
elsewhere refuses it, and a padded size's resources are made once."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import wgpu

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.frustum import padded_camera
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.noise import noise_texture
from hbao_wgpu.params import gpu_constants, resolution_factor
from hbao_wgpu.validation import twin

from helpers import TOL, demo, fg_mask

# A box in the middle of an orthographic view, background all around: half extent 2
# over 64 px (16 px per unit) and R = 2, so the margin is 32 px and every entry of the
# padded projection is a power of two (tests/cpu/test_guard_band.py::
# test_a_power_of_two_orthographic_band_is_exact).
ORTHO = hb.Camera.orthographic(2.0, eye=(0.3, 2.0, 3.0), target=(0, 0, 0), near=0.5, far=10.0, width=64, height=64)
CENTRE_BOX = trimesh.util.concatenate(
    [
        trimesh.creation.box((1.2, 0.2, 1.2)),
        trimesh.creation.box((0.3, 0.8, 0.3), trimesh.transformations.translation_matrix((0.2, 0.4, 0))),
    ]
)
BAND = dict(radius=2.0, guard_band=1.0)


# What the band may change where nothing lies near the edges.  The projection maths is
# exact for ORTHO (the AO passes see the same rays and constants, the noise is rolled
# so each pixel keeps its own, samples leaving the image meet background instead of
# the image's end and are dropped alike, and so are the blur's and upsample's taps),
# and coverage is exact (whole-pixel shifts keep the rasterizer's fixed-point grid).
# But the rasterizer interpolates depth and view position (whose derivatives are the
# normals) in window coordinates, which the margin shifts: their last bits differ
# (measured <= 3.4e-6), and so does the AO (<= 3.4e-6), except where the upsample's
# weights straddle its fallback threshold (upsample.wgsl: one pixel on a crease at
# quarter resolution, measured 0.05 to 0.17).
GBUFFER_TOL = AO_TOL = 1e-5
THRESHOLD_FLIPS = 2


def _same_image(a, b, what):
    np.testing.assert_allclose(b.gbuffer, a.gbuffer, atol=GBUFFER_TOL, rtol=0, err_msg=what)
    assert np.array_equal(fg_mask(a.gbuffer), fg_mask(b.gbuffer)), what
    assert np.abs(a.raw_ao - b.raw_ao).max() <= AO_TOL, what
    assert np.sum(np.abs(a.ao - b.ao) > AO_TOL) <= THRESHOLD_FLIPS, (what, np.abs(a.ao - b.ao).max())


@pytest.mark.parametrize(
    "extra",
    [
        dict(resolution="full"),
        dict(resolution="half"),
        dict(resolution="quarter"),
        dict(layers=2, layer_separation=0.05),
        dict(layers=2, layer_separation=0.05, resolution="half"),
    ],
    ids=["full", "half", "quarter", "layers2", "layers2-half"],
)
def test_band_changes_nothing_where_nothing_is_near_the_edges(renderer, extra):
    s = hb.Settings(noise="blue", blur="bilateral", **extra, radius=2.0)
    a = renderer.render(CENTRE_BOX, ORTHO, s, intermediates=True)
    b = renderer.render(CENTRE_BOX, ORTHO, s.replace(guard_band=1.0), intermediates=True)
    assert b.guard_px == 32 and a.guard_px == 0 and a.padded is None
    assert b.padded["gbuffer"].shape == (128, 128, 4) and b.gbuffer.shape == (64, 64, 4)
    f = resolution_factor(s.for_size(64, 64))  # resolution "auto" resolved by the 64 x 64 image
    assert b.padded["raw_ao"].shape == (128 // f, 128 // f) and b.raw_ao.shape == a.raw_ao.shape
    _same_image(a, b, str(extra))
    if s.layers == 2:
        assert b.padded["gbuffer2"].shape == (128 // f, 128 // f, 4)  # the peel's: at the AO resolution
        np.testing.assert_allclose(b.gbuffer2, a.gbuffer2, atol=GBUFFER_TOL, rtol=0)
        assert (fg_mask(a.gbuffer2)).any()  # layer 2 holds the box's far side and the floor under it
    assert not fg_mask(a.gbuffer)[[0, -1]].any() and not fg_mask(a.gbuffer)[:, [0, -1]].any()  # nothing at the edges
    assert (a.ao[fg_mask(a.gbuffer)] < 0.9).any()  # ...and some occlusion to compare


def test_perspective_band_keeps_the_inner_rays(renderer):
    """A perspective camera's padded frustum is its intrinsics: the float32 matrix entries
    round differently (rays differ by ~1e-8, tests/cpu/test_guard_band.py), on top of
    what _same_image allows; a pixel on a silhouette could then flip to the other surface
    (none does here)."""
    cam = hb.Camera(eye=(0.3, 2.0, 3.0), target=(0, 0, 0), fov_y_deg=45.0, near=0.5, far=10.0, width=64, height=48)
    s = hb.Settings(radius=0.5, noise="white")
    a = renderer.render(CENTRE_BOX, cam, s, intermediates=True)
    b = renderer.render(CENTRE_BOX, cam, s.replace(guard_band=1.0), intermediates=True)
    assert b.guard_px > 0
    _same_image(a, b, "perspective")


def _edge_scene():
    """A floor seen from above filling the image, and a low wall (0.3 high, its top within
    R = 0.5 of the floor) 0.05 beyond the image's left edge (a part of its own, so culling sees it)."""
    floor = trimesh.creation.box((2.0, 0.1, 2.0), trimesh.transformations.translation_matrix((0, -0.05, 0)))
    wall = trimesh.creation.box((0.2, 0.3, 2.0), trimesh.transformations.translation_matrix((-1.15, 0.15, 0)))
    cam = hb.Camera.orthographic(
        1.0, eye=(0, 3, 0), target=(0, 0, 0), up=(0, 0, -1), near=0.5, far=10.0, width=48, height=48
    )
    return [floor, wall], cam


def test_occluders_beyond_the_edge_count_and_are_not_culled(renderer):
    parts, cam = _edge_scene()
    s = hb.Settings(radius=0.5, blur="none", noise="none", bias_deg=0.0)
    a = renderer.render(parts, cam, s)
    b = renderer.render(parts, cam, s.replace(guard_band=1.0))
    assert a.draws == 1 and b.draws == 2  # the widened frustum keeps the wall
    assert b.guard_px == 12  # R / pixel size = 0.5 * 24
    left, middle = (slice(None), slice(0, 3)), (slice(None), slice(20, 28))
    assert b.ao[left].mean() < a.ao[left].mean() - 0.05  # the wall occludes the floor at the left edge
    assert np.array_equal(a.ao[middle], b.ao[middle])  # beyond R of the wall nothing changes


@pytest.mark.parametrize(
    "extra",
    [dict(), dict(resolution="half"), dict(layers=2), dict(layers=2, resolution="half")],
    ids=["full", "half", "layers2", "layers2-half"],
)
def test_gpu_matches_twin_under_a_guard_band(renderer, compare, extra):
    """twin.run_guarded on the padded G-buffer(s) with the padded frame's constants, cropped,
    is the GPU's AO of the image (TOL's reasons hold: the same arithmetic on the same input)."""
    mesh, cam = demo(64, 48)
    s = hb.Settings(radius=0.6, guard_band=0.5, **extra)
    res = renderer.render(mesh, cam, s, intermediates=True)
    g = res.guard_px
    assert g > 0 and res.padded["gbuffer"].shape[:2] == (48 + 2 * g, 64 + 2 * g)
    s = s.for_size(cam.width, cam.height)  # resolution 'auto' as the renderer resolves it: by the image
    pad = padded_camera(cam, g)
    p = gpu_constants(s, Projection.from_camera(pad), pad.width, pad.height, resolution_factor(s))
    noise = noise_texture(s.noise, 64, s.noise_seed)
    raw, out = twin.run_guarded(res.padded["gbuffer"], noise, p, s, g, res.padded.get("gbuffer2"))
    compare(res.raw_ao, raw, *TOL["hbao"], what="raw AO under a guard band")
    tol = (2e-3, 1e-4) if s.resolution != "full" else TOL["blur"]  # upsample weights: exp and powers of f32
    compare(res.ao, out, *(max(a, b) for a, b in zip(tol, TOL["hbao"], strict=True)), what="final AO")


def test_own_gbuffer_input_refuses_a_guard_band(renderer):
    mesh, cam = demo(16)
    g = renderer.render(mesh, cam, intermediates=True).gbuffer
    s = hb.Settings(guard_band=0.5)
    with pytest.raises(ValueError, match=r"guard_band=0.5 needs the mesh.*larger by the margin"):
        renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, s)
    d = renderer.device
    depth = d.create_texture(
        size=(16, 16, 1), format="r32float", usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST
    )
    out = d.create_texture(size=(16, 16, 1), format="r32float", usage=wgpu.TextureUsage.STORAGE_BINDING)
    with pytest.raises(ValueError, match="guard_band=0.5 needs the mesh"):
        renderer.encode_ao(None, depth, cam, out, settings=s, depth_kind="linear")


def test_a_padded_size_is_made_once(renderer):
    """Two renders with the same padded size share textures, pipelines and staging buffers."""
    fresh = Renderer(renderer.device)
    mesh, cam = demo(32)
    gm = fresh.upload(mesh)
    s = hb.Settings(guard_band=0.5, resolution="half")
    first = fresh.render(gm, cam, s)
    builds, staged, keys = (
        fresh.pipeline_builds,
        fresh.resources.staging_created,
        [k for k, _ in fresh.resources.targets.items()],
    )
    second = fresh.render(gm, cam, s)
    g = first.guard_px
    assert keys == [(32 + 2 * g, 32 + 2 * g, 2)]
    assert (fresh.pipeline_builds, fresh.resources.staging_created) == (builds, staged)
    assert [k for k, _ in fresh.resources.targets.items()] == keys
    assert np.array_equal(first.ao, second.ao) and first.ao.shape == (32, 32)
