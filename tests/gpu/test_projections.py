"""Every standard projection: an off-centre perspective (fx != fy allowed) and an
orthographic one pass the checks the centred perspective passes (GPU vs twin,
analytic reconstruction), Camera.from_intrinsics puts known points on the pixels
each convention says, and bad intrinsics or extents are clear errors."""

from __future__ import annotations

import numpy as np
import pytest
from pyglm import glm

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.params import gpu_constants
from hbao_wgpu.validation import twin

from helpers import TOL, plane_mesh, sphere_on_floor, twin_inputs

W, H = 64, 48
VIEW = {"eye": (0.0, 4.0, 5.0), "target": (0.0, 0.5, 0.0), "near": 0.5, "far": 30.0}


def cameras() -> dict:
    """The projections under test, all looking at the sphere on its floor."""
    return {
        "ortho": hb.Camera.orthographic(half_height=2.6, width=W, height=H, **VIEW),
        "ortho_nonsquare": hb.Camera(**VIEW, width=W, height=H, ortho=(2.4, 2.6)),
        "off_centre": hb.Camera.from_intrinsics(55.0, 55.0, 22.0, 30.0, W, H, **VIEW),
        "fx_ne_fy": hb.Camera.from_intrinsics(70.0, 52.0, 36.5, 19.0, W, H, **VIEW),
    }


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("kind", list(cameras()))
def test_gpu_matches_twin_under_each_projection(renderer, compare, kind, estimator):
    """tests/gpu/test_march.py::test_gpu_matches_twin with the other projections:
    the same tolerances (helpers.TOL), so a wrong ray origin, shift or radius scale in
    either the shader or the twin (a sample one texel off) fails."""
    mesh, _ = sphere_on_floor()
    cam = cameras()[kind]
    s = hb.Settings(estimator=estimator, radius=0.8, blur="gaussian", blur_passes=2)
    res = renderer.render(mesh, cam, s, intermediates=True)
    assert np.all(np.isfinite(res.gbuffer))
    assert (res.ao < 0.95).mean() > 0.01, "the scene must show some occlusion for the test to mean anything"
    p, noise = twin_inputs(cam, s)
    compare(res.raw_ao, twin.hbao(res.gbuffer, noise, p, s), *TOL[estimator], what=f"{kind} {estimator} raw AO")
    compare(res.ao, twin.blur(res.raw_ao, res.gbuffer, p, s), *TOL["blur"], what=f"{kind} blur")


@pytest.mark.parametrize("kind", ["ortho", "fx_ne_fy"])
def test_gpu_matches_twin_at_half_resolution(renderer, compare, kind):
    """The downsample/upsample path places points with view_pos (common.wgsl), which
    the shifts and ORTHO reach too (tolerances: helpers.TOL)."""
    mesh, _ = sphere_on_floor()
    cam = cameras()[kind]
    s = hb.Settings(resolution="half", radius=0.8)
    res = renderer.render(mesh, cam, s, intermediates=True)
    p, noise = twin_inputs(cam, s)
    compare(res.raw_ao, twin.hbao(res.gbuffer, noise, p, s), *TOL["hbao"], what=f"{kind} raw AO")
    want = twin.upsample(twin.blur(res.raw_ao, res.gbuffer, p, s), res.gbuffer, p, s)
    compare(res.ao, want, *TOL["blur"], what=f"{kind} upsampled AO")


@pytest.mark.parametrize("encoding", ["ogl", "linear"])
@pytest.mark.parametrize("kind", list(cameras()))
def test_plane_reconstructs_to_ray_plane_hits(renderer, kind, encoding):
    """A tilted plane seen by each projection: the G-buffer normal is the plane's, and
    each pixel's reconstructed point (twin.reconstruct, which linearize_depth.wgsl and
    common.wgsl match) is where the camera's own ray (Camera.pixel_rays, parallel rays
    orthographic) meets the plane."""
    cam = cameras()[kind]
    n_world = np.array([0.2, 1.0, 0.1]) / np.linalg.norm([0.2, 1.0, 0.1])
    s = hb.Settings(blur="none", depth_encoding=encoding)
    g = renderer.render(plane_mesh(n_world, (0, 0, 0), 40.0), cam, s, intermediates=True).gbuffer
    fg = np.sum(g[..., :3] ** 2, -1) > 0.25
    assert fg.mean() > 0.9
    V = cam.view_np()
    n_view = V[:3, :3] @ n_world
    assert np.max(np.abs(g[fg][:, :3] - n_view)) < 1e-4  # float32 derivatives of a large plane
    origin, dirs = cam.pixel_rays()
    tpar = -(origin @ n_world) / (dirs @ n_world)
    hit_view = ((origin + dirs * tpar[..., None]) @ V[:3, :3].T) + V[:3, 3]
    pos = twin.reconstruct(g, gpu_constants(s, Projection.from_camera(cam), W, H), encoding)
    # hbao.wgsl's own placement: point_on(ray_at(q), z) from the ray_* constants
    p = gpu_constants(s, Projection.from_camera(cam), W, H)
    qx, qy = np.meshgrid(np.arange(W, dtype=np.float32) + 0.5, np.arange(H, dtype=np.float32) + 0.5)
    marched = twin.point_on(p, twin.ray_at(p, qx, qy), pos[..., 2])
    for what, got in (("reconstruct", pos), ("ray_at", marched)):
        err = np.linalg.norm(got - hit_view, axis=-1)[fg] / np.abs(hit_view[..., 2])[fg]
        # float32 depth and matrix entries: ~1e-5 of the depth; a half-pixel shift is ~1e-2
        assert err.max() < 2e-4, (what, err.max())


@pytest.mark.parametrize("kind", ["ortho", "fx_ne_fy"])
def test_ray_tracer_sees_what_the_rasterizer_draws(renderer, kind):
    """raytrace.trace_gbuffer follows the projection (Camera.pixel_rays: parallel rays
    from the eye's plane orthographic, shifted ones off-centre): its view positions are
    the G-buffer's reconstructed ones wherever both see the same surface."""
    from hbao_wgpu.validation.raytrace import trace_gbuffer

    mesh, _ = sphere_on_floor()
    cam = cameras()[kind]
    s = hb.Settings(blur="none")
    g = renderer.render(mesh, cam, s, intermediates=True).gbuffer
    pos = twin.reconstruct(g, gpu_constants(s, Projection.from_camera(cam), W, H), "ogl")
    tr = trace_gbuffer(mesh, cam)
    fg = np.sum(g[..., :3] ** 2, -1) > 0.25
    both = tr["hit"] & fg
    # the same coverage but for pixels whose centre lies within rounding of an edge
    assert both.mean() > 0.5 and (tr["hit"] != fg).mean() < 0.01, (both.mean(), (tr["hit"] != fg).mean())
    err = np.linalg.norm(pos - tr["position_view"], axis=-1)[both] / tr["depth_view"][both]
    # pixels on a silhouette may see different triangles (rasterizer and tracer tie-break
    # differently); everywhere else float32 depth rounding, ~1e-5 of the depth
    assert np.median(err) < 1e-4 and (err < 1e-3).mean() > 0.98, (np.median(err), (err < 1e-3).mean())


def _lit_centroid(renderer, cam, point_world) -> tuple[float, float]:
    """(row, column) centroid of the pixels a small square facing the camera at point_world covers."""
    fwd = np.subtract(cam.target, cam.eye)
    g = renderer.render(plane_mesh(fwd, point_world, 0.02), cam, hb.Settings(blur="none"), intermediates=True).gbuffer
    rows, cols = np.nonzero(np.sum(g[..., :3] ** 2, -1) > 0.25)
    assert 1 <= len(rows) <= 16, len(rows)
    return float(rows.mean()), float(cols.mean())


@pytest.mark.parametrize("convention", ["opencv", "opengl"])
def test_from_intrinsics_puts_points_on_the_pixels_each_convention_says(renderer, convention):
    """Points placed with the convention's pinhole formula land on the pixel it names,
    in the rasterised G-buffer, in Camera.pixel_rays and in the OpenGL matrix: OpenCV
    u = fx x / -z + cx (pixel centres at integers, v down), OpenGL window coordinates
    (origin bottom-left, centres at half-integers, y up)."""
    fx, fy, cx, cy = 60.0, 45.0, 25.0, 30.0
    eye, target = (0.0, 0.0, 0.0), (0.0, 0.0, -1.0)  # view space = world space
    cam = hb.Camera.from_intrinsics(fx, fy, cx, cy, W, H, eye, target, near=0.1, far=10, convention=convention)
    for row, col in ((5, 10), (40, 55), (20, 3)):
        u, v = (col, row) if convention == "opencv" else (col + 0.5, H - row - 0.5)
        z = -2.0
        a, b = (u - cx) / fx, (v - cy) / fy
        point = np.array([a * -z, (-b if convention == "opencv" else b) * -z, z])
        # the OpenGL matrix's NDC, back to pixel indices
        clip = np.array(cam.proj_gl(), np.float64) @ np.append(point, 1.0)
        s, t = clip[:2] / clip[3]
        assert ((s + 1) / 2 * W - 0.5, (1 - t) / 2 * H - 0.5) == pytest.approx((col, row), abs=1e-4)
        # the ray tracer's ray through that pixel centre passes through the point
        d = cam.pixel_rays()[1][row, col]
        assert d == pytest.approx(point / np.linalg.norm(point), abs=1e-6)
        assert _lit_centroid(renderer, cam, point) == pytest.approx((row, col), abs=0.01)


def test_orthographic_camera_projects_by_its_extents(renderer):
    """An orthographic camera maps view x in [-half_width, half_width] onto the image
    whatever the depth: a square at (x, y) lands on the same pixel at depth 2 and 8."""
    cam = hb.Camera.orthographic(3.2, 2.4, eye=(0, 0, 0), target=(0, 0, -1), near=0.5, far=20, width=W, height=H)
    for row, col in ((5, 10), (30, 50)):
        x = ((col + 0.5) / W * 2 - 1) * 3.2
        y = (1 - (row + 0.5) / H * 2) * 2.4
        for z in (-2.0, -8.0):
            assert _lit_centroid(renderer, cam, (x, y, z)) == pytest.approx((row, col), abs=0.01)
    origin, dirs = cam.pixel_rays()
    assert np.allclose(dirs, (0, 0, -1))  # parallel rays
    assert origin[5, 10] == pytest.approx(((10.5 / W * 2 - 1) * 3.2, (1 - 5.5 / H * 2) * 2.4, 0.0))


def test_orthographic_ao_does_not_depend_on_the_eye_distance(renderer):
    """Orthographic: the projected radius is R / pixel size at every depth, so moving
    the eye back along its axis leaves the AO as it was (a perspective camera's would
    shrink); 'linear' depth so that only float32 rounding of z differs."""
    mesh, _ = sphere_on_floor()
    s = hb.Settings(radius=0.8, depth_encoding="linear")
    fwd = np.subtract(VIEW["target"], VIEW["eye"]) / np.linalg.norm(np.subtract(VIEW["target"], VIEW["eye"]))
    aos = []
    for back in (0.0, 20.0):
        eye = tuple(np.asarray(VIEW["eye"]) - back * fwd)
        cam = hb.Camera.orthographic(
            half_height=2.6, eye=eye, target=VIEW["target"], near=0.5, far=60, width=W, height=H
        )
        aos.append(renderer.render(mesh, cam, s).ao)
    d = np.abs(aos[0] - aos[1])
    assert (aos[0] < 0.9).mean() > 0.02
    # z rounding (5e-7 relative at 25 units) moves no sample to another texel; a
    # radius that scaled with 1/z would darken the near view by > 0.1 over the sphere
    assert d.mean() < 1e-4 and d.max() < 1e-2, (d.mean(), d.max())


@pytest.mark.parametrize("kind", list(cameras()))
def test_ao_from_gbuffer_takes_each_projection_matrix(renderer, kind):
    """The renderer's own G-buffer and its camera's OpenGL matrix (off-centre or
    orthographic) through ao_from_gbuffer give the render's AO bit for bit."""
    mesh, _ = sphere_on_floor()
    cam = cameras()[kind]
    s = hb.Settings(radius=0.8)
    res = renderer.render(mesh, cam, s, intermediates=True)
    other = renderer.render_gbuffer_input(res.gbuffer[..., :3], res.gbuffer[..., 3], np.array(cam.proj_gl()), s)
    assert np.array_equal(other.ao, res.ao)


def test_projection_from_matrix_reads_each_layout():
    """glm.frustum and glm.ortho matrices give their entries, near and far back."""
    p = Projection.from_matrix(np.array(glm.frustum(-0.3, 0.5, -0.2, 0.4, 0.5, 20.0)))
    assert (p.ortho, p.p02, p.p12) == (False, pytest.approx(0.25), pytest.approx(1 / 3))
    assert (p.near, p.far) == (pytest.approx(0.5, rel=1e-5), pytest.approx(20.0, rel=1e-3))
    o = Projection.from_matrix(np.array(glm.ortho(-1.0, 3.0, -2.0, 2.0, 0.5, 20.0)))
    assert (o.ortho, o.p03, o.p13, o.ndc_shift) == (True, pytest.approx(-0.5), 0.0, (pytest.approx(0.5), -0.0))
    assert (o.near, o.far) == (pytest.approx(0.5, rel=1e-5), pytest.approx(20.0, rel=1e-5))
    # the camera's exact projection and its float32 matrix agree
    for cam in cameras().values():
        a, b = cam.exact_projection(), Projection.from_camera(cam)
        assert np.allclose(a.matrix(), b.matrix(), rtol=1e-6, atol=1e-7)


BAD_CAMERAS = [
    (lambda: hb.Camera.from_intrinsics(0, 50, 32, 24, W, H), ValueError, "fx"),
    (lambda: hb.Camera.from_intrinsics(50, -1, 32, 24, W, H), ValueError, "fy"),
    (lambda: hb.Camera.from_intrinsics("50", 50, 32, 24, W, H), TypeError, "fx"),
    (lambda: hb.Camera.from_intrinsics(50, 50, float("nan"), 24, W, H), ValueError, "cx"),
    (lambda: hb.Camera.from_intrinsics(50, 50, 32, 1e6, W, H), ValueError, "cy"),
    (lambda: hb.Camera.from_intrinsics(50, 50, 32, None, W, H, convention="opengl"), TypeError, "cy"),
    (lambda: hb.Camera.from_intrinsics(50, 50, 32, 24, W, H, convention="vulkan"), ValueError, "convention"),
    (lambda: hb.Camera(intrinsics=(50, 50, 32)), ValueError, "intrinsics"),
    (lambda: hb.Camera(intrinsics=50), TypeError, "intrinsics"),
    (lambda: hb.Camera(intrinsics=(50, 50, 32, 24), ortho=(1, 1)), ValueError, "exclude"),
    (lambda: hb.Camera.orthographic(width=W, height=H), ValueError, "half_width or half_height"),
    (lambda: hb.Camera.orthographic(0.0, width=W, height=H), ValueError, "half_width"),
    (lambda: hb.Camera.orthographic(half_height=float("inf")), ValueError, "half_height"),
    (lambda: hb.Camera.orthographic(half_height="2"), TypeError, "half_height"),
    (lambda: hb.Camera(ortho=(1.0, -2.0)), ValueError, "half_height"),
    (lambda: Projection(1, 1, -0.1, -0.5, ortho=True), ValueError, "p23"),
    (lambda: Projection(1, 1, -0.1, -2.0, p02=0.5, ortho=True), ValueError, "p02"),
    (lambda: Projection(1, 1, -2.0, -1.0, p03=0.5), ValueError, "p03"),
    (lambda: Projection(1, 1, -2.0, -1.0, ortho=1), TypeError, "ortho"),
    (
        lambda: Projection.from_matrix(np.array(glm.perspective(1.0, 1.0, 0.1, 10)) + np.eye(4)[[1]]),
        ValueError,
        "row 3",
    ),
]


@pytest.mark.parametrize("make, error, needle", BAD_CAMERAS)
def test_bad_intrinsics_and_extents_are_clear_errors(make, error, needle):
    with pytest.raises(error, match=needle):
        make()
