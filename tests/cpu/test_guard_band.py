"""Settings.guard_band on the CPU: the padded camera keeps the image's rays, the margin
follows the projected radius (view and scene radius, perspective and orthographic),
the nearest visible depth of a box is exact, and bad values are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.frustum import nearest_visible_depth, padded_camera
from hbao_wgpu.params import crop_guard, gpu_constants, guard_margin, shift_noise

CAMERAS = {
    "fov": hb.Camera(eye=(1, 2, 5), target=(0, 0, 0), width=48, height=32),
    "intrinsics": hb.Camera.from_intrinsics(40.0, 44.0, 20.0, 18.0, 48, 32, eye=(1, 2, 5)),
    "ortho": hb.Camera.orthographic(2.0, eye=(1, 2, 5), width=48, height=32),
}


@pytest.mark.parametrize("kind", list(CAMERAS))
def test_inner_rays_are_the_cameras(kind):
    """The padded camera's inner W x H pixels see the camera's own rays (world space),
    to float64 rounding of the widened frustum; near and far (so the depth encoding) stay."""
    cam = CAMERAS[kind]
    pad = padded_camera(cam, 8)
    assert (pad.width, pad.height) == (48 + 16, 32 + 16) and (pad.near, pad.far) == (cam.near, cam.far)
    o, d = cam.pixel_rays()
    o2, d2 = pad.pixel_rays()
    inner = (slice(8, -8), slice(8, -8))
    np.testing.assert_allclose(d2[inner], d, atol=1e-12)
    np.testing.assert_allclose(np.broadcast_to(o2, d2.shape)[inner], np.broadcast_to(o, d.shape), atol=1e-12)
    # ...and the float32 projection the GPU gets puts the inner pixels at the same view points
    p, q = Projection.from_camera(cam), Projection.from_camera(pad)
    np.testing.assert_allclose(q.pixel_rays(pad.height, pad.width)[1][inner], p.pixel_rays(32, 48)[1], atol=1e-6)
    assert padded_camera(cam, 0) is cam


def test_a_power_of_two_orthographic_band_is_exact():
    """half extent 2 over 64 px, margin 32: every projection entry of the padded camera is a
    power of two, so its rays are the camera's bit for bit (the GPU test
    tests/gpu/test_guard_band.py::test_band_changes_nothing_where_nothing_is_near_the_edges relies on it)."""
    cam = hb.Camera.orthographic(2.0, width=64, height=64)
    pad = padded_camera(cam, 32)
    assert np.array_equal(pad.pixel_rays()[0][32:-32, 32:-32], cam.pixel_rays()[0])
    assert Projection.from_camera(pad).p00 == 0.25


def test_nearest_visible_depth_is_exact():
    cam = hb.Camera(eye=(0, 0, 5), target=(0, 0, 0), fov_y_deg=90.0, near=0.1, far=100.0, width=32, height=32)
    # a box whose nearest face (z = 1) faces the camera: depth 4
    assert nearest_visible_depth([(-1, -1, -1), (1, 1, 1)], cam) == pytest.approx(4.0)
    # a box beside the view: only its part inside the 90-degree frustum counts, whose
    # nearest point lies on the frustum's right plane x = depth (view x = 3 at depth 3)
    assert nearest_visible_depth([(3, -1, -10), (4, 1, 4)], cam) == pytest.approx(3.0)
    # wholly outside (behind the camera; beside the frustum): None
    assert nearest_visible_depth([(-1, -1, 6), (1, 1, 7)], cam) is None
    assert nearest_visible_depth([(50, -1, -1), (51, 1, 1)], cam) is None
    # the camera inside the box: the near plane
    assert nearest_visible_depth([(-10, -10, -10), (10, 10, 10)], cam) == pytest.approx(0.1)


def _scale(cam):
    return float(gpu_constants(hb.Settings(), Projection.from_camera(cam), cam.width, cam.height)["proj_scale"])


def test_margin_is_the_projected_radius_at_the_nearest_visible_point():
    cam = hb.Camera(eye=(0, 0, 5), target=(0, 0, 0), fov_y_deg=90.0, near=0.1, far=100.0, width=64, height=64)
    box = [(-1, -1, -1), (1, 1, 1)]  # nearest depth 4
    r_px = 0.5 * _scale(cam) / 4.0  # 0.5 * 32 / 4 = 4 px
    s = hb.Settings(radius=0.5, guard_band=1.0)
    assert guard_margin(s, cam, box, 16384) == math.ceil(r_px) == 4
    assert guard_margin(s.replace(guard_band=2.5), cam, box, 16384) == 10
    # rounded up to the resolution factor, so the AO blocks keep their source texels
    assert guard_margin(s.replace(guard_band=1.25, resolution="quarter"), cam, box, 16384) == 8
    assert guard_margin(s.replace(guard_band=0.0), cam, box, 16384) == 0
    # clamped to max_radius_px, to the image's larger side and to what the device holds
    near = [(-1, -1, 3), (1, 1, 4.5)]  # nearest depth 0.5: 32 px
    assert guard_margin(s.replace(max_radius_px=6.0), cam, near, 16384) == 6
    assert guard_margin(s.replace(radius=100.0, max_radius_px=4096.0), cam, near, 16384) == 64
    assert guard_margin(s.replace(radius=100.0, max_radius_px=4096.0), cam, near, 100) == 18
    # nothing in view: no band
    assert guard_margin(s, cam, [(-1, -1, 6), (1, 1, 7)], 16384) == 0


def test_margin_of_a_scene_radius_and_an_orthographic_view():
    """A 'scene' radius is resolved first (Settings.for_scene, as Renderer.render does);
    an orthographic view projects R to R / pixel size at every depth."""
    ortho = hb.Camera.orthographic(2.0, width=64, height=64)  # 16 px per unit
    s = hb.Settings(radius=0.25, radius_unit="scene", guard_band=1.0).for_scene(2.0)  # R = 0.5
    assert guard_margin(s, ortho, [(-1, -1, -1), (1, 1, 1)], 16384) == 8


@pytest.mark.parametrize("value", [-0.1, 4.5, float("nan"), float("inf")])
def test_bad_guard_band_values_are_refused(value):
    with pytest.raises(ValueError, match="guard_band"):
        hb.Settings(guard_band=value)
    with pytest.raises(TypeError, match="guard_band"):
        hb.Settings(guard_band="1")


def test_crop_and_noise_shift_undo_the_padding():
    a = np.arange(100.0).reshape(10, 10)
    assert np.array_equal(crop_guard(np.pad(a, 3), 3), a) and crop_guard(a, 0) is a
    noise = np.random.default_rng(0).random((8, 8, 4))
    k = 3
    shifted = shift_noise(noise, k)
    idx = np.arange(20)
    # the padded texel i + k reads what texel i reads without the band (noise[i % N])
    assert np.array_equal(shifted[(idx + k) % 8][:, (idx + k) % 8], noise[idx % 8][:, idx % 8])
    assert shift_noise(noise, 16) is noise
