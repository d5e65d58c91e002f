"""What a render call does beyond its passes: background and early-outs, reuse of pipelines
and textures, meshes of every format and transform, bad input before any GPU work."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.params import gpu_constants
from hbao_wgpu.validation import twin

from helpers import demo, quad

# ---------------------------------------------------------------- behaviour


def test_background_is_one_and_never_darkens(renderer):
    """A single plane facing the camera, background all around: no occlusion anywhere."""
    cam = hb.Camera(eye=(0, 0, 3), target=(0, 0, 0), width=48, height=48)
    plane = quad(0.0, half=0.6)
    s = hb.Settings(bias_deg=0.0, blur="none")
    res = renderer.render(plane, cam, s, intermediates=True)
    bg = np.sum(res.gbuffer[..., :3] ** 2, -1) < 0.25
    assert bg.any() and (~bg).any()
    assert np.all(res.ao[bg] == 1.0)
    # exact-plane samples differ from the tangent by float rounding only
    assert res.ao.min() > 0.999, res.ao.min()


def test_radius_below_one_pixel_early_out(renderer):
    mesh, cam = demo()
    res = renderer.render(mesh, cam, hb.Settings(radius=1e-4, blur="none"))
    assert np.all(res.ao == 1.0)


def test_second_call_reuses_pipelines_and_textures(renderer):
    mesh, cam = demo()
    renderer.render(mesh, cam)
    builds, targets = renderer.pipeline_builds, dict(renderer.resources.targets.items())
    renderer.render(mesh, cam)
    renderer.render(mesh, cam.with_size(cam.width, cam.height))
    assert renderer.pipeline_builds == builds
    assert dict(renderer.resources.targets.items()) == targets


def test_ao_from_own_gbuffer_matches_render(renderer):
    mesh, cam = demo()
    s = hb.Settings()
    res = renderer.render(mesh, cam, s, intermediates=True)
    other = hb.ao_from_gbuffer(res.gbuffer[..., :3], res.gbuffer[..., 3], np.array(cam.proj_gl()), s)
    np.testing.assert_array_equal(other.ao, res.ao)


@pytest.mark.parametrize("ortho", [False, True])
@pytest.mark.parametrize("encoding", ["ogl", "linear"])
def test_gbuffer_pass_writes_the_view_z_of_its_stored_depth(renderer, encoding, ortho):
    """The G-buffer pass's second target holds exactly what the depth linearisation
    (twin.linearize_depth, the own-G-buffer path's pass) makes of the stored depth:
    the same decode, bit for bit, and 0 on background."""
    from hbao_wgpu.gpu.readback import _read_array, readback

    mesh = hb.demo_scene()
    cam = hb.Camera.orthographic(half_height=2.0, eye=(2, 2.5, 3.5), width=40, height=24) if ortho else demo(40, 24)[1]
    s = hb.Settings(depth_encoding=encoding)
    res = renderer.render(mesh, cam, s, intermediates=True)
    t = renderer.resources.targets_for(40, 24, 1)
    enc = renderer.device.create_command_encoder()
    r = readback(enc, renderer.resources, t.view_z, 4, 1, renderer.max_readback_bytes)
    renderer.device.queue.submit([enc.finish()])
    z = _read_array(r)
    p = gpu_constants(s, Projection.from_camera(cam), 40, 24)
    want = twin.linearize_depth(res.gbuffer, p, encoding)
    assert 0.2 < (want != 0).mean() < 1.0, "the view must hold surface and background"
    np.testing.assert_array_equal(z.view(np.uint32), want.view(np.uint32))


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "glb"])
def test_mesh_formats_load(renderer, tmp_path, ext):
    box = trimesh.creation.box(extents=(1, 1, 1))
    path = tmp_path / f"box.{ext}"
    box.export(path)
    soup = hb.to_soup(str(path))
    assert len(soup.faces) == 12
    res = renderer.render(str(path), hb.Camera(eye=(2, 2, 2), width=16, height=16))
    assert res.ao.shape == (16, 16)


def test_scene_transforms_are_applied():
    sc = trimesh.Scene()
    sc.add_geometry(
        trimesh.creation.box(extents=(1, 1, 1)), transform=trimesh.transformations.translation_matrix((5, 0, 0))
    )
    sc.add_geometry(trimesh.creation.box(extents=(1, 1, 1)))
    b = hb.to_soup(sc).bounds
    np.testing.assert_allclose(b, [[-0.5, -0.5, -0.5], [5.5, 0.5, 0.5]])


# ---------------------------------------------------------------- bad input


def _bad_meshes():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    nan = v.copy()
    nan[1, 0] = np.nan
    inf = v.copy()
    inf[2, 2] = np.inf
    return {
        "nan": trimesh.Trimesh(nan, [[0, 1, 2]], process=False),
        "inf": trimesh.Trimesh(inf, [[0, 1, 2]], process=False),
        "empty": trimesh.Trimesh(),
        "empty_list": [],
        "empty_scene": trimesh.Scene(),
        "missing_file": "/nonexistent/mesh.obj",
        "not_a_mesh": 42,
    }


BAD_MESH_MESSAGES = {
    "nan": "NaN or Inf",
    "inf": "NaN or Inf",
    "empty": "empty",
    "empty_list": "empty list",
    "empty_scene": "no triangle meshes",
    "missing_file": "not found",
    "not_a_mesh": "cannot use int as a mesh",
}


@pytest.mark.parametrize("name", list(_bad_meshes()))
def test_bad_mesh_raises_before_gpu_work(renderer, monkeypatch, name):
    # Any texture or submission for this render would mean GPU work began.
    res = renderer.resources
    monkeypatch.setattr(res, "targets_for", lambda *a: pytest.fail("textures touched before validation"))
    monkeypatch.setattr(renderer, "_run", lambda *a, **k: pytest.fail("work encoded before validation"))
    with pytest.raises(ValueError, match=BAD_MESH_MESSAGES[name]):
        renderer.render(_bad_meshes()[name], hb.Camera(width=8, height=8))


def test_size_beyond_device_limit(renderer):
    side = renderer.max_side + 1
    if side > 16384:
        cam = hb.Camera(width=16384, height=16)
        renderer.max_side, old = 8192, renderer.max_side  # pretend a smaller device
        try:
            with pytest.raises(ValueError, match="max-texture-dimension-2d"):
                renderer.render(trimesh.creation.box(), cam)
        finally:
            renderer.max_side = old
    else:
        with pytest.raises(ValueError, match="max-texture-dimension-2d"):
            renderer.render(trimesh.creation.box(), hb.Camera(width=side, height=16))
