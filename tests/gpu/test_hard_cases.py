"""Hard cases for screen-space AO: depth precision, scale, grazing
angles, silhouettes, bad geometry, image borders, radius extremes, empty views
and degenerate-but-valid settings.

Every case runs the GPU passes and the NumPy twin and checks the invariants
(`check_case`): all AO finite in [0, 1]; no NaN/Inf in the G-buffer or raw AO;
GPU == twin within the core tolerances (helpers.TOL); bit-identical output
run to run.  Failures write gpu / twin / diff images to test-artifacts/<test>/.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

import hbao_wgpu as hb
from hbao_wgpu.noise import noise_texture
from hbao_wgpu.params import Projection, gpu_constants
from hbao_wgpu.validation import twin

from helpers import TOL, demo, fg_mask, plane_mesh, quad, scaled_view
from helpers import compare as _compare

EPS32 = float(np.finfo(np.float32).eps)
# Same picture at another scale or distance: float32 rounding of positions can flip a
# sample (snap floor, u32(r_px), a horizon comparison).  One flip moves one pixel by a
# part of one direction's share (1/directions of the AO): max 0.1; mean 1e-4 allows
# that on ~1 pixel in 1000.
SCALE_MAX_TOL, SCALE_MEAN_TOL = 0.1, 1e-4


# ---------------------------------------------------------------- the invariants


def _bits(a):
    return np.ascontiguousarray(a, np.float32).view(np.uint32)


def check_case(renderer, save, scene, cam, s, what=""):
    """Render twice; check every invariant; return (result, twin raw AO, params)."""
    r1 = renderer.render(scene, cam, s, intermediates=True)
    r2 = renderer.render(scene, cam, s, intermediates=True)
    p = gpu_constants(s, Projection.from_camera(cam), cam.width, cam.height)
    noise = noise_texture(s.noise, 64, s.noise_seed)
    problems = []
    for name in ("gbuffer", "raw_ao", "ao") + (("gbuffer2",) if s.layers == 2 else ()):
        a, b = getattr(r1, name), getattr(r2, name)
        if not np.all(np.isfinite(a)):
            problems.append(f"{name} has {int((~np.isfinite(a)).sum())} non-finite values")
        if not np.array_equal(_bits(a), _bits(b)):
            problems.append(f"{name} differs run to run")
    for name in ("raw_ao", "ao"):
        a = getattr(r1, name)
        if not (np.all(a >= 0) and np.all(a <= 1)):
            problems.append(f"{name} outside [0, 1]: [{np.nanmin(a)}, {np.nanmax(a)}]")
    g = r1.gbuffer
    n2 = np.sum(g[..., :3].astype(np.float64) ** 2, -1)
    fg = n2 >= 0.25
    if not np.all(np.abs(n2[fg] - 1) < 1e-5):  # normalised in float32: |n|^2 = 1 to a few ulp
        problems.append("foreground normals not unit length")
    if not np.all((g[~fg] == [0, 0, 0, 1]).all(-1)):
        problems.append("background texels are not the clear value (0, 0, 0, 1)")
    raw = twin.hbao(g, noise, p, s, r1.gbuffer2 if s.layers == 2 else None)
    blurred = twin.blur(r1.raw_ao, g, p, s)
    if problems:
        where = save(gpu=r1.ao, gpu_raw=r1.raw_ao, twin=raw, diff=r1.raw_ao - raw)
        pytest.fail(f"{what}: " + "; ".join(problems) + f" (images in {where})")
    if not np.all(np.isfinite(raw)) or not np.all((raw >= 0) & (raw <= 1)):
        pytest.fail(f"{what}: twin AO not finite in [0, 1]")
    _compare(r1.raw_ao, raw, *TOL[s.estimator], save, f"{what} raw AO")
    if s.blur_enabled:
        _compare(r1.ao, blurred, *TOL["blur"], save, f"{what} blur")
    else:
        assert np.array_equal(_bits(r1.ao), _bits(r1.raw_ao)), f"{what}: no blur, yet ao != raw_ao"
    return r1, raw, p


def scaled(mesh, k):
    m = mesh.copy()
    m.apply_scale(k)
    return m


def demo48(width=48, height=48):
    return demo(width, height)


# ---------------------------------------------------------------- depth precision

RATIOS = [10.0, 1e2, 1e4, 1e6]


def _depths(ratio):
    """View distances from just behind near to just before far (near = 1)."""
    return [1.0001, math.sqrt(ratio), 0.5 * ratio, 0.99 * ratio, 0.9999 * ratio]


def depth_error(renderer, ratio, encoding, dist, size=8):
    """Max relative error of the reconstructed view z of a plane facing the camera at `dist`."""
    cam = hb.Camera(eye=(0, 0, 0), target=(0, 0, -1), near=1.0, far=ratio, width=size, height=size)
    s = hb.Settings(depth_encoding=encoding, blur="none")
    g = renderer.render(quad(-dist, 2 * dist), cam, s, intermediates=True).gbuffer
    assert fg_mask(g).all(), f"plane at {dist} (near 1, far {ratio:g}) not drawn everywhere"
    p = gpu_constants(s, Projection.from_camera(cam), size, size)
    z = twin.view_z(p, g[..., 3], encoding).astype(np.float64)
    return float(np.max(np.abs(z + dist) / dist))


@pytest.mark.parametrize("encoding", ["ogl", "linear"])
@pytest.mark.parametrize("ratio", RATIOS, ids=[f"far_over_near_{r:g}" for r in RATIOS])
def test_depth_reconstruction_error_vs_depth(renderer, encoding, ratio):
    """Surfaces at the near plane, in between, and close to far are all drawn (reversed-Z
    rasterizer depth: with the conventional one a plane at 0.9999 far was clipped at
    far/near = 1e4) and reconstruct to their view z within a bound.

    Measured (lavapipe), max relative z error, near = 1:
      linear: <= 1.0e-7 at every depth and ratio (one float32 rounding of -z_view);
      ogl:    ratio 1e2: 2e-6 | 1e4: 5e-4 at 0.99 far | 1e6: 1.3e-2 at 0.5 far -- it grows
              like eps32 * z / near (float32 spacing of d near 1, times dz/dd = z^2/near).
    """
    for dist in _depths(ratio):
        err = depth_error(renderer, ratio, encoding, dist)
        if encoding == "linear":
            # -z_view is stored as is: error = float32 rounding (eps/2) of the interpolated
            # z plus one of the vertex transform; 4 eps leaves room, 1e-6 would be 8 eps
            assert err <= 4 * EPS32, (dist, err)
        else:
            # model: spacing eps32 of d near 1 times |dz/dd| / z = 2 z (f - n) / (f n) ~ 2 z / n,
            # plus the rounding of p22 = -(f+n)/(f-n) (relative eps32 * f / n of 1 + p22);
            # factor 4 over the model for the fragment's own float32 d computation
            bound = 4 * EPS32 * (2 * dist + ratio) + 4 * EPS32
            assert err <= bound, (dist, err, bound)


def test_linear_depth_bounds_error_where_ogl_does_not(renderer):
    """At far/near = 1e6 the 'ogl' encoding loses percent-level depth far away; 'linear'
    stays at float32 rounding.  Documents the growth with a test that can fail both ways."""
    ogl = depth_error(renderer, 1e6, "ogl", 5e5)
    lin = depth_error(renderer, 1e6, "linear", 5e5)
    assert lin <= 4 * EPS32
    assert ogl > 1e-3, ogl  # if ogl stopped losing precision, the setting's doc is wrong


@pytest.mark.parametrize("encoding", ["ogl", "linear"])
@pytest.mark.parametrize("where", ["at_near", "close_to_far"])
@pytest.mark.parametrize("ratio", [10.0, 1e3, 1e6], ids=lambda r: f"far_over_near_{r:g}")
def test_scene_at_near_and_far_invariants(renderer, save_failure_images, encoding, where, ratio):
    """The demo scene scaled so that it sits just behind near or just before far."""
    scene = hb.demo_scene()
    base = hb.demo_camera(40, 32)
    eye0, tgt0 = np.array(base.eye), np.array(base.target)
    dv = np.linalg.norm(scene.vertices - eye0, axis=1)  # every vertex is in front (demo camera)
    # scale the scene about the eye: nearest vertex 1.001 near, or farthest 0.999 far
    k = 1.001 / dv.min() if where == "at_near" else 0.999 * ratio / dv.max()
    cam = hb.Camera(eye=tuple(eye0 * k), target=tuple(tgt0 * k), fov_y_deg=50, near=1.0, far=ratio, width=40, height=32)
    s = hb.Settings(depth_encoding=encoding, radius=0.5 * k)
    res, raw, _ = check_case(renderer, save_failure_images, scaled(scene, k), cam, s, f"{where} {ratio:g}")
    assert fg_mask(res.gbuffer).mean() > 0.5
    ref = renderer.render(scene, base, hb.Settings(depth_encoding=encoding, radius=0.5), intermediates=True).raw_ao
    d = np.abs(res.raw_ao.astype(np.float64) - ref)
    print(f"{where} {ratio:g} {encoding}: vs unscaled demo mean {d.mean():.3g} max {d.max():.3g}")
    # Measured mean |diff| to the unscaled demo: linear <= 1e-7 everywhere (max 1e-5);
    # ogl the same at near, 5e-5 close to far at 1e3, 2.9e-2 (max 0.34) close to far at 1e6.
    if encoding == "linear" or ratio <= 10:
        assert d.mean() < SCALE_MEAN_TOL and d.max() < SCALE_MAX_TOL, (d.mean(), d.max())
    else:  # ogl far away: bounded, not exact (measured 2.9e-2 at 1e6); 0.1 would mean breakage
        assert d.mean() < 0.1, d.mean()


def test_far_near_beyond_float32_is_a_clear_error(renderer):
    """far/near = 1e8: float32 -(f+n)/(f-n) is -1, the projection cannot hold it."""
    builds = renderer.pipeline_builds
    with pytest.raises(ValueError, match="far/near"):
        renderer.render(quad(-10.0, 30.0), hb.Camera(near=1.0, far=1e8, width=4, height=4))
    assert renderer.pipeline_builds == builds


# ---------------------------------------------------------------- scene scale

# The accepted radius range is [1e-9, 1e12] (Settings.radius); at radius 0.6 k these
# scales reach both ends.  Below 1e-8 and above 1e10 the G-buffer's |cross(dpdx, dpdy)|^2
# under- or overflows float32 unless the derivatives are rescaled first (gbuffer.wgsl).
SCALES = [1.7e-9, 1e-8, 1e-3, 1e-1, 1e2, 1e4, 1e10, 1e11, 1.6e12]


def _same_picture(save, ref, res, what):
    """Same normals (all but a few rasterisation-edge pixels) and the same raw AO."""
    fg = fg_mask(ref.gbuffer) & fg_mask(res.gbuffer)
    dn = np.abs(res.gbuffer[..., :3].astype(np.float64) - ref.gbuffer[..., :3]).max(-1)[fg]
    changed = float(np.mean(dn > 1e-3))
    d = np.abs(res.raw_ao.astype(np.float64) - ref.raw_ao)
    if not (changed <= 0.005 and d.mean() < SCALE_MEAN_TOL and d.max() < SCALE_MAX_TOL):
        where = save(gpu=res.raw_ao, twin=ref.raw_ao, diff=d)
        pytest.fail(
            f"{what}: {changed:.1%} of normals changed; AO max |diff| {d.max():.3g}, mean {d.mean():.3g} ({where})"
        )


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("encoding", ["ogl", "linear"])
@pytest.mark.parametrize("k", SCALES, ids=lambda k: f"scale_{k:g}")
def test_ao_is_scale_invariant_over_the_whole_range(renderer, save_failure_images, k, encoding, estimator):
    """Scene, camera, near/far and radius all scaled by k: the same normals and AO."""
    scene, cam = demo48(40, 40)
    s = hb.Settings(estimator=estimator, depth_encoding=encoding, radius=0.6)
    ref = renderer.render(scene, cam, s, intermediates=True)
    scene_k, cam_k = scaled_view(scene, cam, k)
    s_k = s.replace(radius=0.6 * k)
    res, _, _ = check_case(renderer, save_failure_images, scene_k, cam_k, s_k, f"scale {k:g}")
    _same_picture(save_failure_images, ref, res, f"scale {k:g}")


OFFSETS = [1e4, 1e5, 1e6, 1e7, 1e8]


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("offset", OFFSETS, ids=lambda o: f"offset_{o:g}")
def test_ao_is_invariant_to_a_world_offset(renderer, save_failure_images, offset, estimator):
    """Scene and camera moved together by a large offset (survey and CAD coordinates):
    the same normals and AO, because vertices reach float32 only relative to the
    mesh's origin and the view matrix is composed in float64."""
    scene, cam = demo48(40, 40)
    s = hb.Settings(estimator=estimator, radius=0.6)
    ref = renderer.render(scene, cam, s, intermediates=True)
    o = np.array([1.0, 0.5, -1.0]) * offset
    moved = scene.copy()
    moved.apply_translation(o)
    cam_o = dataclasses.replace(cam, eye=tuple(np.add(cam.eye, o)), target=tuple(np.add(cam.target, o)))
    res, _, _ = check_case(renderer, save_failure_images, moved, cam_o, s, f"offset {offset:g}")
    _same_picture(save_failure_images, ref, res, f"offset {offset:g}")


# ---------------------------------------------------------------- grazing angles

GRAZING = [85.0, 88.0, 89.0, 89.9]


@pytest.mark.parametrize("encoding", ["ogl", "linear"])
@pytest.mark.parametrize("bias", [0.0, 30.0], ids=lambda b: f"bias_{b:g}")
@pytest.mark.parametrize("angle", GRAZING, ids=lambda a: f"floor_at_{a:g}deg")
def test_grazing_floor_is_unoccluded(renderer, save_failure_images, angle, bias, encoding):
    """A flat floor seen with the centre ray at `angle` from its normal: no false occlusion."""
    h = 1.0
    dist = h / math.cos(math.radians(angle))  # eye to the floor point under the centre ray
    target = (0.0, 0.0, -h * math.tan(math.radians(angle)))
    cam = hb.Camera(eye=(0, h, 0), target=target, near=0.05, far=4 * dist, width=48, height=32)
    floor = plane_mesh((0, 1, 0), (0, 0, 0), 8 * dist)
    s = hb.Settings(bias_deg=bias, depth_encoding=encoding, radius=0.5)
    res, _, _ = check_case(renderer, save_failure_images, floor, cam, s, f"floor {angle}")
    fg = fg_mask(res.gbuffer)
    assert fg.mean() > 0.2
    # a plane occludes nothing: samples on it differ from its tangent by float rounding,
    # which at bias 0 may raise the horizon by ~1e-6 per sample.  Measured min raw AO over
    # 85..89.9 deg, both encodings: 0.999993 at bias 0, 0.999999 at bias 30; 0.99 leaves room.
    lo = res.raw_ao[fg].min()
    print(f"grazing {angle} bias {bias} {encoding}: min raw AO {lo:.6f}")
    assert lo > 0.99, lo


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("fov", [60.0, 90.0])
def test_oblique_floor_stays_open_with_two_layers(renderer, save_failure_images, fov, estimator):
    """A flat floor under a wide view, two layers: off the image's centre the view rays
    are oblique, and the segment behind a floor texel next to the pixel (layer 1's depth
    guess) rises, by elevation sine, above the tangent though it lies below the floor.
    Points below the pixel's plane must occlude nothing (hbao_sectors.wgsl above_plane)."""
    cam = hb.Camera(eye=(0, 1.0, 0), target=(0, 0, -3.0), fov_y_deg=fov, near=0.05, far=40, width=64, height=48)
    floor = plane_mesh((0, 1, 0), (0, 0, 0), 40.0)
    s = hb.Settings(estimator=estimator, radius=1.0, layers=2, directions=16, steps=16, bias_deg=0.0, blur="none")
    s = s.replace(max_radius_px=256.0)
    res, _, _ = check_case(renderer, save_failure_images, floor, cam, s, f"oblique floor {fov} {estimator}")
    fg = fg_mask(res.gbuffer)
    assert fg.mean() > 0.3
    ao = res.raw_ao[fg]
    if estimator == "gtao":
        # GTAO's bins clamp at the tangent, so layer 2 adds nothing on a plane; one layer
        # GTAO's own darkening off the image's centre (min 0.979 at 90 deg) is not this case
        one = renderer.render(floor, cam, s.replace(layers=1), intermediates=True).raw_ao[fg]
        np.testing.assert_allclose(ao, one, atol=1e-6)
        return
    # Without the plane clip HBAO measured min 0.976 (60 deg) and 0.931 (90 deg), mean
    # darkening 1.4e-3 and 1.1e-2; with it, exactly 1.  0.995: one bin of one direction is
    # 1/512 of the AO, so float rounding may flip two on a pixel; the mean allows ~1 in 20.
    assert ao.min() > 0.995, ao.min()
    assert (1.0 - ao).mean() < 1e-4, (1.0 - ao).mean()


def test_surface_edge_on_to_the_camera(renderer, save_failure_images):
    """A plane through the eye (seen edge-on: zero screen area) next to a box."""
    edge_on = plane_mesh((1, 0, 0), (0, 0, -5), 4.0)  # plane x = 0 contains the eye and the view axis
    box = trimesh.creation.box(extents=(1, 1, 1))
    box.apply_translation((1.2, 0, -5))
    cam = hb.Camera(eye=(0, 0, 0), target=(0, 0, -1), near=0.1, far=20, width=33, height=31)
    res, _, _ = check_case(renderer, save_failure_images, [edge_on, box], cam, hb.Settings(), "edge-on")
    fg = fg_mask(res.gbuffer)
    n = res.gbuffer[..., :3]
    # the column of the edge-on plane (x = 0 projects to the centre column 16) may get
    # fragments; whatever it gets must be a unit normal facing the camera
    assert fg.any()
    pos = twin.reconstruct(res.gbuffer, gpu_constants(hb.Settings(), Projection.from_camera(cam), 33, 31), "ogl")
    assert np.all(np.sum(n[fg] * pos[fg], -1) <= 1e-6)


def test_walls_parallel_to_the_view_direction(renderer, save_failure_images):
    """A corridor looking down its axis: walls, floor and ceiling at grazing incidence
    towards the vanishing point; flat, so unoccluded away from the corners."""
    parts = [
        plane_mesh(n, c, 50.0)
        for n, c in [
            ((1, 0, 0), (-1, 0, -50)),
            ((-1, 0, 0), (1, 0, -50)),
            ((0, 1, 0), (0, -1, -50)),
            ((0, -1, 0), (0, 1, -50)),
        ]
    ]
    cam = hb.Camera(eye=(0, 0, 0), target=(0, 0, -1), near=0.05, far=200, width=41, height=41)
    s = hb.Settings(depth_encoding="linear", radius=0.3)
    res, _, _ = check_case(renderer, save_failure_images, parts, cam, s, "corridor")
    # pixels on the two diagonals see the corners (true occlusion); away from them, flat
    i, j = np.mgrid[0:41, 0:41]
    off_diag = (np.abs(i - j) > 4) & (np.abs(i + j - 40) > 4) & fg_mask(res.gbuffer)
    assert off_diag.sum() > 500
    assert res.raw_ao[off_diag].min() > 0.99, res.raw_ao[off_diag].min()
    corner = (np.abs(i - j) <= 1) & (np.abs(i - 20) > 3) & (np.abs(i - 20) < 12)
    assert res.raw_ao[corner].mean() < 0.95  # the corners do occlude: the test can see AO


# ---------------------------------------------------------------- silhouettes


@pytest.mark.parametrize("gap", [0.5, 0.9, 1.5, 3.0], ids=lambda g: f"gap_{g:g}R")
def test_no_halo_behind_silhouette_beyond_attenuation(renderer, save_failure_images, gap):
    """An L-shaped occluder floating `gap` * R in front of a wall facing the camera.

    Every occluder point is >= gap * R from the wall, so with W(r) = 1 - r^2 / R^2 a
    wall pixel can lose at most W_max = max(0, 1 - gap^2) of its AO (each direction's
    sum of W * (sin h_i - sin h_(i-1)) is <= W_max * (1 - sin bias)).  Raw AO and the
    bilateral blur must stay above 1 - W_max; the Gaussian blur is depth-blind by design.
    """
    R = 0.5
    wall = quad(-10.0, 6.0)
    zf = -10.0 + gap * R  # back of the occluder
    plate = trimesh.creation.box(extents=(2.0, 2.0, 0.2))
    plate.apply_translation((0, 0, zf + 0.1))
    fin = trimesh.creation.box(extents=(0.2, 2.0, 1.0))  # a crease so the occluder has dark AO
    fin.apply_translation((0.0, 0.0, zf + 0.7))
    cam = hb.Camera(eye=(0.3, 0.2, 0), target=(0, 0, -10), fov_y_deg=40, near=0.5, far=30, width=48, height=48)
    w_max = max(0.0, 1.0 - gap * gap)
    for blur in ("none", "bilateral"):
        s = hb.Settings(radius=R, depth_encoding="linear", blur=blur, blur_passes=4, bias_deg=0.0)
        res, _, p = check_case(renderer, save_failure_images, [wall, plate, fin], cam, s, f"gap {gap} {blur}")
        z = -res.gbuffer[..., 3]
        on_wall = fg_mask(res.gbuffer) & (np.abs(z + 10) < 1e-3)
        assert (fg_mask(res.gbuffer) & ~on_wall).sum() > 100, "the occluder must be in view"
        lo = res.ao[on_wall].min()  # all wall pixels, the ones at the edge included
        print(
            f"gap {gap} blur {blur}: wall min AO {lo:.5f}, allowed {1 - w_max:.5f}; "
            f"occluder min AO {res.ao[~on_wall & fg_mask(res.gbuffer)].min():.3f}"
        )
        # 1e-5: float32 rounding of the sums (blur weights across the edge are exp(-(8 gap)^2))
        assert lo >= 1.0 - w_max - 1e-5, (lo, 1 - w_max)
        if gap <= 0.5 and blur == "none":  # well within R the occluder does darken the wall: the bound bites
            assert lo < 1 - 1e-3, lo
    # measured (48x48, bias 0): wall min raw AO 0.989 at gap 0.5 (allowed 0.25), 1.0 from 0.9 on;
    # bilateral: wall stays 1.0 beside an occluder whose crease is at 0.78 (gap 1.5)


# ---------------------------------------------------------------- awkward geometry


def _box_in_view():
    cam = hb.Camera(eye=(2.0, 1.5, 3.0), target=(0, 0, 0), near=0.1, far=20, width=40, height=36)
    floor = plane_mesh((0, 1, 0), (0, -0.5, 0), 3.0)
    return trimesh.creation.box(extents=(1, 1, 1)), floor, cam


def test_thin_objects(renderer, save_failure_images):
    """A 1e-4 thick plate on edge and a pole thinner than a pixel standing on a floor."""
    _, floor, cam = _box_in_view()
    plate = trimesh.creation.box(extents=(1e-4, 0.8, 1.2))
    pole = trimesh.creation.cylinder(radius=2e-3, height=1.5, sections=6)
    pole.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    pole.apply_translation((0.6, 0.25, 0.3))
    res, _, _ = check_case(renderer, save_failure_images, [floor, plate, pole], cam, hb.Settings(), "thin")
    assert fg_mask(res.gbuffer).mean() > 0.3


def test_single_and_subpixel_triangles_have_face_normals(renderer, save_failure_images):
    """A finely tessellated sphere far enough that its triangles cover ~1 pixel or less:
    derivative normals are still the faces' (helper invocations), within the facet angle."""
    sph = trimesh.creation.icosphere(subdivisions=5, radius=1.0)  # 20480 faces, facets ~1 deg
    cam = hb.Camera(eye=(0, 0, 12), target=(0, 0, 0), fov_y_deg=20, near=1, far=30, width=40, height=40)
    res, _, p = check_case(renderer, save_failure_images, sph, cam, hb.Settings(), "subpixel")
    g = res.gbuffer
    fg = fg_mask(g)
    assert fg.sum() > 200  # a disc of ~9 px radius
    pos = twin.reconstruct(g, p, "ogl")
    centre_view = cam.view_np() @ [0, 0, 0, 1]
    true_n = pos[fg] - centre_view[:3]
    true_n /= np.linalg.norm(true_n, axis=-1, keepdims=True)
    cosang = np.sum(true_n * g[fg][:, :3], -1)
    # facet normal vs the sphere's: facets span ~1.1 deg (subdiv 5); silhouette pixels sample
    # a face whose centre is off the pixel centre: 5 deg covers both; a wrong normal is > 20 deg
    assert np.degrees(np.arccos(np.clip(cosang, -1, 1))).max() < 5.0


def _clean_and(extra_faces, extra_vertices=None):
    box, floor, cam = _box_in_view()
    m = trimesh.util.concatenate([box, floor])
    v = np.asarray(m.vertices, float)
    f = np.asarray(m.faces)
    if extra_vertices is not None:
        off = len(v)
        v = np.vstack([v, extra_vertices])
        extra_faces = np.asarray(extra_faces) + off
    dirty = trimesh.Trimesh(v, np.vstack([f, extra_faces]), process=False)
    clean = trimesh.Trimesh(v, f, process=False)
    return clean, dirty, cam


def test_degenerate_and_zero_area_triangles(renderer, save_failure_images):
    """Repeated-index, coincident-vertex and collinear triangles draw nothing: the G-buffer
    is bit-identical to the mesh without them."""
    collinear = [[0, 0, 0.2], [0.5, 0.5, 0.7], [1.0, 1.0, 1.2]]
    coincident = [[0.3, 0.6, 0.1]] * 3
    clean, dirty, cam = _clean_and([[0, 0, 0], [1, 1, 2], [0, 1, 2], [3, 4, 5]], np.array(collinear + coincident))
    res, _, _ = check_case(renderer, save_failure_images, dirty, cam, hb.Settings(), "degenerate")
    ref = renderer.render(clean, cam, hb.Settings(), intermediates=True)
    assert np.array_equal(_bits(res.gbuffer), _bits(ref.gbuffer))
    assert np.array_equal(_bits(res.ao), _bits(ref.ao))


def test_duplicated_vertices_and_faces(renderer, save_failure_images):
    """Unmerged vertices (every face its own) and every face drawn twice: same image."""
    box, floor, cam = _box_in_view()
    m = trimesh.util.concatenate([box, floor])
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    split = trimesh.Trimesh(v[f].reshape(-1, 3), np.arange(f.size).reshape(-1, 3), process=False)
    doubled = trimesh.Trimesh(v, np.vstack([f, f]), process=False)
    ref = renderer.render(m, cam, hb.Settings(), intermediates=True)
    for name, mesh in (("split", split), ("doubled", doubled)):
        res, _, _ = check_case(renderer, save_failure_images, mesh, cam, hb.Settings(), name)
        assert np.array_equal(_bits(res.gbuffer), _bits(ref.gbuffer)), name


def test_inverted_winding(renderer, save_failure_images):
    """Faces flipped: normals still face the camera; same G-buffer up to interpolation
    rounding (the barycentrics run the other way round)."""
    box, floor, cam = _box_in_view()
    m = trimesh.util.concatenate([box, floor])
    flipped = trimesh.Trimesh(m.vertices, np.asarray(m.faces)[:, ::-1], process=False)
    ref = renderer.render(m, cam, hb.Settings(), intermediates=True)
    res, _, _ = check_case(renderer, save_failure_images, flipped, cam, hb.Settings(), "flipped")
    assert np.array_equal(fg_mask(res.gbuffer), fg_mask(ref.gbuffer))
    # last-bit differences of interpolated positions: 1e-5 on normals and depth
    np.testing.assert_allclose(res.gbuffer, ref.gbuffer, atol=1e-5)
    assert np.abs(res.ao - ref.ao).mean() < SCALE_MEAN_TOL


def test_non_manifold_mesh(renderer, save_failure_images):
    """Three fins sharing one edge, a T-junction and a lone face on a floor."""
    v = np.array(
        [
            [0, -0.5, 0],
            [0, 0.7, 0],
            [0.8, 0.1, 0],
            [-0.6, 0.1, 0.5],
            [-0.3, 0.1, -0.7],
            [0.4, 0.3, 0],
            [0.4, -0.5, 0.6],
            [0.4, -0.5, -0.6],
        ],
        float,
    )
    f = [[0, 1, 2], [0, 1, 3], [0, 1, 4], [5, 6, 7], [2, 6, 7]]
    _, floor, cam = _box_in_view()
    res, _, _ = check_case(
        renderer, save_failure_images, [trimesh.Trimesh(v, f, process=False), floor], cam, hb.Settings(), "non-manifold"
    )
    assert (res.raw_ao < 0.9).any()  # the fins occlude the floor


# ---------------------------------------------------------------- image borders and sizes

SIZES = [(1, 1), (2, 2), (3, 517), (517, 3), (7, 5), (31, 33), (65, 9)]


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("w, h", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_odd_and_tiny_image_sizes(renderer, save_failure_images, w, h, estimator):
    """Samples leave the image on every side; workgroups overhang the image."""
    scene, cam = demo48(w, h)
    check_case(renderer, save_failure_images, scene, cam, hb.Settings(estimator=estimator, radius=1.0), f"{w}x{h}")


@pytest.mark.parametrize("wide", [True, False], ids=["max_side_x1", "1x_max_side"])
def test_largest_size_the_device_allows(renderer, save_failure_images, wide):
    """renderer.max_side (lavapipe: 16384) along one axis, 1 pixel along the other."""
    n = min(renderer.max_side, hb.camera.MAX_SIDE)
    w, h = (n, 1) if wide else (1, n)
    scene, cam = demo48(w, h)
    res, _, _ = check_case(renderer, save_failure_images, scene, cam, hb.Settings(radius=1.0), f"{w}x{h}")
    assert fg_mask(res.gbuffer).any()


def test_beyond_the_device_limit_is_a_clear_error(renderer):
    builds = renderer.pipeline_builds
    n = renderer.max_side + 1
    # the device's limit, or the largest image any call takes (camera.MAX_SIDE) where that is lower
    with pytest.raises(ValueError, match="max-texture-dimension-2d|width|height|pixels a side"):
        renderer.render_gbuffer_input(
            np.zeros((1, n, 3), np.float32), np.ones((1, n), np.float32), hb.Camera(width=4, height=4)
        )
    assert renderer.pipeline_builds == builds


# ---------------------------------------------------------------- radius extremes


def test_radius_below_one_pixel_everywhere(renderer, save_failure_images):
    scene, cam = demo48()
    res, _, _ = check_case(renderer, save_failure_images, scene, cam, hb.Settings(radius=1e-3), "tiny radius")
    assert np.all(res.raw_ao == 1.0)  # early-out: exactly 1


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("max_px", [64.0, 4096.0], ids=lambda m: f"clamp_{m:g}px")
def test_radius_larger_than_the_image(renderer, save_failure_images, max_px, estimator):
    scene, cam = demo48(24, 20)
    s = hb.Settings(radius=1e6, max_radius_px=max_px, estimator=estimator)
    res, _, _ = check_case(renderer, save_failure_images, scene, cam, s, "huge radius")
    assert res.raw_ao.min() < 0.9  # everything in view occludes everything


# ---------------------------------------------------------------- nothing to see


def test_empty_view(renderer, save_failure_images):
    """The scene is entirely behind the camera."""
    scene, cam = demo48()
    away = hb.Camera(
        eye=cam.eye,
        target=tuple(2 * np.array(cam.eye) - np.array(cam.target)),
        near=cam.near,
        far=cam.far,
        width=48,
        height=48,
    )
    res, _, _ = check_case(renderer, save_failure_images, scene, away, hb.Settings(), "looking away")
    assert not fg_mask(res.gbuffer).any() and np.all(res.ao == 1.0)


def test_scene_outside_the_frustum_sideways(renderer, save_failure_images):
    box = trimesh.creation.box(extents=(1, 1, 1))
    box.apply_translation((50, 0, -5))
    cam = hb.Camera(eye=(0, 0, 0), target=(0, 0, -1), width=16, height=12)
    res, _, _ = check_case(renderer, save_failure_images, box, cam, hb.Settings(), "off to the side")
    assert np.all(res.ao == 1.0)


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
def test_camera_inside_a_closed_mesh(renderer, save_failure_images, estimator):
    """Inside a sphere: every pixel sees its inner (back-facing) side; concave, so occluded."""
    sph = trimesh.creation.icosphere(subdivisions=3, radius=3.0)
    cam = hb.Camera(eye=(0.5, 0.2, 0.1), target=(0, 0, -1), near=0.05, far=20, width=32, height=32)
    res, _, _ = check_case(
        renderer, save_failure_images, sph, cam, hb.Settings(estimator=estimator, radius=4.0, bias_deg=0.0), "inside"
    )
    assert fg_mask(res.gbuffer).all()
    assert res.raw_ao.mean() < 0.99


# ---------------------------------------------------------------- degenerate-but-valid settings

DEGENERATE = {
    "one_direction_group": dict(directions=4),
    "one_step": dict(steps=1),
    "bias_89deg": dict(bias_deg=89.0),
    "bias_89deg_gtao": dict(bias_deg=89.0, estimator="gtao"),
    "no_noise_one_step": dict(steps=1, directions=4, noise="none"),
    "zero_blur_passes_gaussian": dict(blur="gaussian", blur_passes=0),
    "zero_blur_passes_bilateral": dict(blur="bilateral", blur_passes=0),
    "blur_none": dict(blur="none"),
    "64_gaussian_passes": dict(blur="gaussian", blur_passes=64),
    "64_wide_passes": dict(blur="gaussian_wide", blur_passes=64),
    "64_bilateral_passes": dict(blur="bilateral", blur_passes=64),
    "no_attenuation_no_snap": dict(attenuation=False, snap=False),
    "max_strength": dict(strength=10.0),
    "zero_strength": dict(strength=0.0),
}


@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_but_valid_settings(renderer, save_failure_images, name):
    scene, cam = demo48(40, 32)
    s = hb.Settings(radius=0.8, **DEGENERATE[name])
    res, _, _ = check_case(renderer, save_failure_images, scene, cam, s, name)
    if s.strength == 0:
        assert np.all(res.raw_ao == 1.0)
    if name.startswith("64_"):
        assert res.ao.std() < res.raw_ao.std()  # blurred


# ---------------------------------------------------------------- property tests


@st.composite
def random_case(draw):
    k = 10.0 ** draw(st.floats(-3, 4))
    kind = draw(st.sampled_from(["box", "sphere", "soup", "soup_on_floor"]))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    if kind == "box":
        mesh = trimesh.creation.box(extents=rng.uniform(0.05, 2, 3))
    elif kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=int(rng.integers(1, 4)), radius=rng.uniform(0.2, 1.5))
    else:
        n = int(rng.integers(1, 25))
        v = rng.uniform(-1, 1, (3 * n, 3))
        if rng.random() < 0.3:
            v[3:6] = v[0]  # a degenerate face
        mesh = trimesh.Trimesh(v, np.arange(3 * n).reshape(-1, 3), process=False)
        if kind == "soup_on_floor":
            mesh = trimesh.util.concatenate([mesh, plane_mesh((0, 1, 0), (0, -1, 0), 4.0)])
    mesh.apply_scale(k)
    dist = draw(st.floats(1.5, 8.0))
    cam = hb.Camera.orbit(
        (0, 0, 0),
        dist * k,
        draw(st.floats(0, 360)),
        draw(st.floats(-80, 80)),
        fov_y_deg=draw(st.floats(15, 120)),
        width=draw(st.integers(1, 48)),
        height=draw(st.integers(1, 48)),
        near=0.05 * k,
        far=dist * k * 4,
    )
    s = hb.Settings(
        radius=draw(st.floats(0.05, 2.0)) * k,
        estimator=draw(st.sampled_from(["hbao", "gtao"])),
        depth_encoding=draw(st.sampled_from(["ogl", "linear"])),
        blur=draw(st.sampled_from(["gaussian", "bilateral", "none"])),
        bias_deg=draw(st.sampled_from([0.0, 30.0])),
    )
    return mesh, cam, s


# Property tests: the invariants on random scenes, cameras and scales.  Derandomized so CI
# is reproducible; 60 examples of <= 48x48 take ~5 s on lavapipe.
@hsettings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(case=random_case())
def test_property_random_scenes_keep_the_invariants(renderer, save_failure_images, case):
    mesh, cam, s = case
    check_case(renderer, save_failure_images, mesh, cam, s, f"random {cam} {s}")


@hsettings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(k=st.floats(-3, 4), az=st.floats(0, 360), el=st.floats(5, 60))
def test_property_scale_invariance(renderer, save_failure_images, k, az, el):
    """Random view of the demo scene, then the same at scale 10^k (radius alike)."""
    scene = hb.demo_scene()
    k = 10.0**k
    cam = hb.Camera.orbit((0, 0.5, 0), 5.0, az, el, width=32, height=24, near=0.1, far=30)
    cam_k = hb.Camera.orbit((0, 0.5 * k, 0), 5.0 * k, az, el, width=32, height=24, near=0.1 * k, far=30 * k)
    s = hb.Settings(radius=0.6, depth_encoding="linear")
    a = renderer.render(scene, cam, s, intermediates=True).raw_ao
    res, _, _ = check_case(renderer, save_failure_images, scaled(scene, k), cam_k, s.replace(radius=0.6 * k), "scale")
    d = np.abs(res.raw_ao.astype(np.float64) - a)
    # the orbit camera is rebuilt from scaled floats: its matrices round differently,
    # which can flip a sample or two more than in the exact-scale test above
    if not (d.mean() < 3 * SCALE_MEAN_TOL and d.max() <= SCALE_MAX_TOL):
        save_failure_images(gpu=res.raw_ao, twin=a, diff=d)
    assert d.mean() < 3 * SCALE_MEAN_TOL and d.max() <= SCALE_MAX_TOL, (k, d.mean(), d.max())


# ---------------------------------------------------------------- two layers (Settings.layers = 2)


def _empty_layer_two_cases():
    """name -> (mesh parts, camera) whose peel keeps nothing: a tilted floor alone and
    twice (z-fighting), and a wall with another 0.2 behind it (< layer_separation x R =
    0.25 here; a wall facing the camera, so the view-z gap is 0.2 on every ray)."""
    floor = plane_mesh((0, 1, 0), (0, 0, 0), 3.0)
    tilted = hb.Camera(eye=(0.5, 1.5, 2.5), target=(0, 0, 0), near=0.5, far=20, width=40, height=32)
    facing = hb.Camera(eye=(0.3, 0.2, 3.0), target=(0.3, 0.2, 0), near=0.5, far=20, width=40, height=32)
    return {
        "plane": ([floor], tilted),
        "coincident": ([floor, floor.copy()], tilted),
        "closer_than_separation": ([quad(0.0, 5.0), quad(-0.2, 5.0)], facing),
    }


@pytest.mark.parametrize("case", ["plane", "coincident", "closer_than_separation"])
def test_two_layers_with_an_empty_second_layer_are_one_layer(renderer, save_failure_images, case):
    """The peel keeps nothing, layer 2 is background everywhere, and the AO is the
    one-layer AO bit for bit (LAYERS = 2 with z2 = 0 takes no layer-2 candidate), at
    full resolution (finite in [0, 1], the twin's: check_case) and at half."""
    parts, cam = _empty_layer_two_cases()[case]
    s = hb.Settings(radius=0.5, layers=2)
    res, _, _ = check_case(renderer, save_failure_images, parts, cam, s, f"{case}, two layers")
    assert not fg_mask(res.gbuffer2).any(), "layer 2 holds a surface"
    np.testing.assert_array_equal(res.ao, renderer.render(parts, cam, s.replace(layers=1)).ao)
    half = s.replace(resolution="half")
    np.testing.assert_array_equal(
        renderer.render(parts, cam, half).ao, renderer.render(parts, cam, half.replace(layers=1)).ao
    )


@pytest.mark.parametrize("encoding", ["ogl", "linear"])
@pytest.mark.parametrize("k", [SCALES[0], SCALES[-1]], ids=lambda k: f"scale_{k:g}")
def test_two_layers_are_scale_invariant_at_the_ends_of_the_range(renderer, save_failure_images, k, encoding):
    """The demo (its layer 2 holds the floor under the objects) scaled by the smallest and
    largest accepted factor, with two layers: finite, in [0, 1], the twin's, and the
    picture at scale 1 (_same_picture)."""
    scene, cam = demo48(40, 40)
    s = hb.Settings(depth_encoding=encoding, radius=0.6, layers=2)
    ref = renderer.render(scene, cam, s, intermediates=True)
    assert fg_mask(ref.gbuffer2).mean() > 0.05  # layer 2 is not empty: the test reaches its march
    scene_k, cam_k = scaled_view(scene, cam, k)
    res, _, _ = check_case(renderer, save_failure_images, scene_k, cam_k, s.replace(radius=0.6 * k), f"scale {k:g}")
    _same_picture(save_failure_images, ref, res, f"two layers, scale {k:g}")
