"""Ray-traced ground truth (hbao_wgpu.validation.raytrace) against closed-form AO.

embreex is a declared dependency of the test extra, so it is imported
normally: a missing install fails here instead of skipping the checks.
"""

from __future__ import annotations

import math
import sys
import tracemalloc

import embreex  # noqa: F401
import numpy as np
import pytest

from hbao_wgpu.camera import Camera
from hbao_wgpu.validation import closed_form as cf
from hbao_wgpu.validation.raytrace import RayScene, samples_for_stderr, stderr_bound, trace_ao, trace_gbuffer

SIZE = 96  # 9216 pixels per image: enough for the statistics below, fast on 2 cores
SAMPLES = 256  # stderr_bound(256) = 0.031 per pixel


@pytest.fixture(scope="module")
def scenes():
    cache = {}

    def get(name):
        if name not in cache:
            sc = cf.ALL_SCENES[name](size=SIZE)
            cache[name] = (sc, RayScene(sc.mesh))
        return cache[name]

    return get


# --------------------------------------------------------------------------
# error rule


def test_stderr_bound_and_inverse():
    assert stderr_bound(256) == pytest.approx(0.03125)
    assert stderr_bound(64) == pytest.approx(0.0625)
    assert samples_for_stderr(0.03125) == 256
    assert samples_for_stderr(0.03) == 278
    assert stderr_bound(samples_for_stderr(0.01)) <= 0.01
    with pytest.raises(ValueError):
        samples_for_stderr(0.0)
    with pytest.raises(ValueError):
        stderr_bound(0)


def test_missing_embreex_names_the_extra(monkeypatch):
    sc = cf.wall(size=8)
    for mod in [m for m in sys.modules if m == "embreex" or m.startswith("embreex.")]:
        monkeypatch.setitem(sys.modules, mod, None)
    monkeypatch.setitem(sys.modules, "embreex", None)
    with pytest.raises(ImportError, match=r"pip install '\.\[reference\]' in the clone"):
        trace_ao(sc.mesh, sc.camera, 1.0, samples=4)


def test_argument_checks(scenes):
    sc, rs = scenes("wall")
    cam = sc.camera.with_size(8, 8)
    # Each bad argument is refused with an error that names it: ValueError for a bad
    # value, TypeError for a wrong type.
    for kw, err in (
        ({"radius": 0.0}, ValueError),
        ({"radius": float("nan")}, ValueError),
        ({"radius": "1"}, TypeError),
        ({"samples": 0}, ValueError),
        ({"samples": 2.5}, TypeError),
        ({"estimand": "gtao"}, ValueError),
        ({"estimand": None}, TypeError),
        ({"chunk_rays": 0}, ValueError),
        ({"offset": -1.0}, ValueError),
        ({"offset": float("inf")}, ValueError),
        ({"offset_rel": -1e-4}, ValueError),
        ({"attenuation": "yes"}, TypeError),
    ):
        args = {"radius": 1.0, **kw}
        with pytest.raises(err, match=next(iter(kw))):
            trace_ao(rs, cam, **args)
    # Good values of the same kinds pass, NumPy scalars included.
    r = trace_ao(rs, cam, np.float32(1.0), samples=np.int64(2), offset=0.0, attenuation=np.bool_(True))
    assert r["samples"] == 2 and r["attenuation"] is True


# --------------------------------------------------------------------------
# closed forms against brute-force quadrature (no ray tracing)


@pytest.mark.parametrize(
    "estimand,attenuation", [("uniform", True), ("uniform", False), ("cosine", False), ("cosine", True)]
)
def test_closed_forms_match_quadrature(estimand, attenuation):
    # The midpoint quadrature on 256 x 512 cells is within ~1e-4 of the
    # exact integral even where W jumps (hard radius); 1e-3 is a wide margin
    # that any wrong formula (errors of 1e-2 and more) still fails.
    q = cf.hemisphere_quadrature
    for R in (math.inf, 2.0, 0.7):
        for d in (0.3, 1.0, 2.5):
            exact = float(cf.sphere_floor_ao(d, R, estimand, attenuation))
            num = q((0, 1, 0), cf._sphere_distance((d, 0, 0), (0, 1, 0), 1.0), R, estimand, attenuation)
            assert exact == pytest.approx(num, abs=1e-3), (R, d)
    for c in (0.05, 0.4, 0.9):
        exact = float(cf.wall_ao(c, estimand, attenuation))
        num = q((0, 1, 0), cf._plane_distance((0, 0, c), (0, 0, 0), (0, 0, 1)), 1.0, estimand, attenuation)
        assert exact == pytest.approx(num, abs=1e-3), c
    for a, b in ((0.3, 0.5), (0.1, 0.9), (0.7, 0.8)):
        f1 = cf._plane_distance((a, 0, b), (0, 0, 0), (1, 0, 0))
        f2 = cf._plane_distance((a, 0, b), (0, 0, 0), (0, 0, 1))
        num = q((0, 1, 0), lambda w, f1=f1, f2=f2: np.minimum(f1(w), f2(w)), 1.0, estimand, attenuation)
        assert float(cf.two_walls_ao(a, b, 1.0, estimand, attenuation)) == pytest.approx(num, abs=1e-3)
    # Known values at R = inf (docs/validation.md, "Closed forms"): wall 1/2, corner 1/4, groove centre.
    assert float(cf.wall_ao(0.0, estimand, attenuation)) == pytest.approx(0.5)
    assert float(cf.two_walls_ao(0.5, 0.5, math.inf, estimand, attenuation)) == pytest.approx(0.25, abs=1e-4)
    centre = cf.profile_ao(-math.atan(0.5), math.atan(0.5), estimand)
    expect = 0.5 / math.sqrt(0.25 + 1.0) if estimand == "cosine" else 2.0 / math.pi * math.atan(0.5)
    assert centre == pytest.approx(expect)


# --------------------------------------------------------------------------
# (a) ray tracing against closed forms

# (scene, radius (None: the scene's own), estimand, attenuation, bias allowance)
# The bias allowance covers what the closed forms leave out, not the Monte
# Carlo noise (handled by the reported stderr):
#   * quadrature and 1-D tables in closed_form: <= 1e-4;
#   * the icosphere's flat faces (<= 3e-4 inside the sphere) and the ray
#     origin offset (1e-4 of the coordinate scale, ~6e-4 here): < 1e-4 in AO;
#   * "infinite" planes are 1000 units across: at R = inf rays that pass
#     their edge (horizontal within ~height/1000 rad) are lost: <= 2e-3 of
#     the hemisphere on the sphere and in the groove; nothing at finite R.
CASES = [
    ("sphere_on_floor", math.inf, "uniform", True, 2e-3),
    ("sphere_on_floor", math.inf, "cosine", False, 2e-3),
    ("sphere_on_floor", 2.0, "uniform", True, 3e-4),
    ("sphere_on_floor", 2.0, "cosine", False, 3e-4),
    ("wall", 1.0, "uniform", True, 3e-4),
    ("wall", 1.0, "uniform", False, 3e-4),
    ("wall", 1.0, "cosine", False, 3e-4),
    ("corner", 1.0, "uniform", True, 3e-4),
    ("corner", 1.0, "cosine", False, 3e-4),
    ("groove", math.inf, "uniform", True, 2e-3),
    ("groove", math.inf, "cosine", False, 2e-3),
]


@pytest.mark.parametrize(
    "name,radius,estimand,attenuation,bias",
    CASES,
    ids=[f"{c[0]}-R{c[1]}-{c[2]}-{'att' if c[3] else 'hard'}" for c in CASES],
)
def test_trace_matches_closed_form(scenes, name, radius, estimand, attenuation, bias):
    sc, rs = scenes(name)
    r = trace_ao(rs, sc.camera, radius, samples=SAMPLES, estimand=estimand, attenuation=attenuation, seed=7)
    gb = r["gbuffer"]
    exact = sc.analytic(gb["position_world"], gb["normal_world"], radius, estimand, attenuation)
    ok = np.isfinite(exact)
    # The formulas must cover most of the image, or the test proves little.
    assert ok.sum() >= 0.5 * SIZE * SIZE and ok.sum() >= 0.95 * r["hit"].sum()
    assert np.all(r["ao"][~r["hit"]] == 1.0)
    err = r["ao"][ok].astype(np.float64) - exact[ok]
    # Per-pixel sigma: the reported stderr, floored at 1/samples.  The
    # sample standard deviation is 0 when all samples agree, which happens at
    # pixels whose true occlusion p is ~1/samples or less; there the error is
    # about p, i.e. ~1/samples.
    sigma = np.maximum(r["stderr"][ok].astype(np.float64), 1.0 / SAMPLES)
    n = err.size
    # 1. No bias: pixels are independent (one random rotation each), so the
    # mean error has standard deviation sqrt(sum sigma^2)/n (~2e-4 here);
    # 5 of those is a one-in-a-million false alarm for an unbiased tracer.
    tol_mean = 5.0 * math.sqrt(np.sum(sigma**2)) / n + bias
    assert abs(err.mean()) <= tol_mean, (err.mean(), tol_mean)
    # 2. The reported stderr is honest: for i.i.d. samples rms(err) ~
    # rms(sigma) with a relative spread of ~1/sqrt(2n) ~ 1% over n ~ 9000
    # pixels; the stratified samples do better (about a quarter).  A 20%
    # margin is >10 spreads, and a wrong weighting (uniform/cosine differ by
    # up to 0.06) or radius still fails.
    rms_err = math.sqrt(np.mean(err**2))
    assert rms_err <= 1.2 * math.sqrt(np.mean(sigma**2)) + bias, rms_err
    # 3. No outliers: a 5-sigma pixel error has probability ~6e-7 per pixel.
    assert np.mean(np.abs(err) > 5.0 * sigma + bias) <= 1e-3


# --------------------------------------------------------------------------
# (b) the two estimands differ as the closed forms say


def test_uniform_and_cosine_differ_like_closed_forms(scenes):
    sc, rs = scenes("sphere_on_floor")
    ru = trace_ao(rs, sc.camera, math.inf, samples=SAMPLES, estimand="uniform", seed=1)
    rc = trace_ao(rs, sc.camera, math.inf, samples=SAMPLES, estimand="cosine", seed=2)
    gb = ru["gbuffer"]
    p = gb["position_world"]
    floor = ru["hit"] & (np.abs(p[..., 1]) < 1e-3) & (gb["normal_world"][..., 1] > 0.999)
    d = np.hypot(p[..., 0], p[..., 2])
    # Closed forms: uniform sqrt(1 - 1/D^2) minus cosine 1 - 1/D^3 is
    # positive near the sphere (+0.17 at d = 0.4, +0.06 at d = 1: HBAO's
    # solid-angle weighting is lighter there), changes sign at d = 1.543 and
    # is negative further out (-0.02 at d = 2.6: the sphere is then near the
    # horizon, where the cosine weight is small).
    for lo, hi, sign in ((0.3, 1.2, 1.0), (2.0, 4.0, -1.0)):
        sel = floor & (d > lo) & (d < hi)
        assert sel.sum() > 200, (lo, hi)
        D2 = d[sel] ** 2 + 1.0
        expect = np.sqrt(1.0 - 1.0 / D2) - (1.0 - D2**-1.5)
        assert np.all(sign * expect > 0.01)
        got = ru["ao"][sel].astype(np.float64) - rc["ao"][sel]
        # Independent seeds: the per-pixel variance of the difference is the
        # sum of the two; 5 standard deviations of the mean, plus 2e-3 for the
        # geometry (see CASES).
        s2 = ru["stderr"][sel].astype(np.float64) ** 2 + rc["stderr"][sel].astype(np.float64) ** 2
        tol = 5.0 * math.sqrt(s2.sum()) / sel.sum() + 2e-3
        assert abs(got.mean() - expect.mean()) <= tol, (lo, hi, got.mean(), expect.mean(), tol)
        # ... and the gap is resolved: its sign is beyond doubt.
        assert sign * got.mean() > 3 * tol, (lo, hi, got.mean(), tol)


# --------------------------------------------------------------------------
# (c) chunking and threading do not change results


@pytest.mark.parametrize("estimand", ["cosine", "uniform"])
def test_chunking_does_not_change_results(estimand):
    sc = cf.wall(size=24)
    cam = sc.camera
    kw = dict(samples=64, estimand=estimand, seed=3)
    ref = trace_ao(RayScene(sc.mesh, threads=1), cam, 1.0, chunk_rays=10**8, **kw)
    rs2 = RayScene(sc.mesh, threads=2)
    # Whole pixels per batch: per-pixel sums see the same samples in the same
    # order, so results are bit-identical.
    for chunk in (64 * 50, 64 * 7, 128):
        r = trace_ao(rs2, cam, 1.0, chunk_rays=chunk, **kw)
        assert np.array_equal(r["ao"], ref["ao"]) and np.array_equal(r["stderr"], ref["stderr"]), chunk
    # Batches smaller than a pixel's samples: the hard count is still exact;
    # a float sum of W over parts can differ in the last bits.
    for chunk in (48, 12):
        r = trace_ao(rs2, cam, 1.0, chunk_rays=chunk, **kw)
        if estimand == "cosine":
            assert np.array_equal(r["ao"], ref["ao"]), chunk
        else:
            np.testing.assert_allclose(r["ao"], ref["ao"], rtol=0, atol=1e-6)
    # And a different seed does change it.
    other = trace_ao(rs2, cam, 1.0, chunk_rays=10**8, **{**kw, "seed": 4})
    assert not np.array_equal(other["ao"], ref["ao"])


# --------------------------------------------------------------------------
# (d) chunk_rays bounds memory


def _peak_bytes(fn):
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_chunk_rays_bounds_memory(scenes):
    sc, rs = scenes("sphere_on_floor")
    cam = sc.camera.with_size(256, 256)
    hits = trace_gbuffer(rs, cam)["hit"].sum()
    chunk = 1 << 14

    def run(samples):
        return lambda: trace_ao(rs, cam, 2.0, samples=samples, estimand="cosine", chunk_rays=chunk)

    peak64 = _peak_bytes(run(64))
    peak256 = _peak_bytes(run(256))
    # All rays at once would need at least their float32 origins and
    # directions: 24 bytes a ray (100 MB at 64 samples).  With 16k-ray batches
    # what remains is the per-pixel images (~300 bytes a pixel, ~20 MB) and
    # one batch (~70 bytes a ray, ~1 MB).
    all_at_once = 24 * hits * 64
    assert peak64 < 0.3 * all_at_once, (peak64, all_at_once)
    # The peak does not grow with the sample count (4x the rays here).
    assert peak256 < 1.2 * peak64, (peak256, peak64)


# --------------------------------------------------------------------------
# G-buffer


def test_gbuffer_geometry(scenes):
    sc, rs = scenes("sphere_on_floor")
    cam = sc.camera
    gb = trace_gbuffer(rs, cam)
    hit = gb["hit"]
    assert 0.5 * hit.size < hit.sum() < hit.size  # floor, sphere, and some sky
    H, W = cam.height, cam.width
    for key, shape, dtype in (
        ("position_view", (H, W, 3), np.float32),
        ("normal_view", (H, W, 3), np.float32),
        ("depth_view", (H, W), np.float32),
        ("hit", (H, W), np.bool_),
    ):
        assert gb[key].shape == shape and gb[key].dtype == dtype, key
    pv, nv = gb["position_view"].astype(np.float64), gb["normal_view"].astype(np.float64)
    assert np.all(np.isnan(pv[~hit])) and np.all(nv[~hit] == 0) and np.all(np.isnan(gb["depth_view"][~hit]))
    # View space is the camera's: position_view = V @ position_world.
    view = cam.view_np()
    expect = gb["position_world"][hit] @ view[:3, :3].T + view[:3, 3]
    np.testing.assert_allclose(pv[hit], expect, atol=1e-5)
    np.testing.assert_allclose(gb["depth_view"][hit], -pv[hit][:, 2], rtol=1e-6)
    assert np.all((gb["depth_view"][hit] >= cam.near) & (gb["depth_view"][hit] <= cam.far))
    # Unit normals facing the camera (which sits at the view-space origin).
    np.testing.assert_allclose(np.linalg.norm(nv[hit], axis=1), 1.0, atol=1e-6)
    assert np.all(np.einsum("ij,ij->i", nv[hit], pv[hit]) < 0)
    # Floor hits are where the pixel-centre rays meet y = 0.
    eye, dirs = cam.pixel_rays()
    floor = hit & (gb["face_index"] < 2)  # the floor is the first two triangles
    t = -eye[1] / dirs[floor][:, 1]
    np.testing.assert_allclose(gb["position_world"][floor], eye + t[:, None] * dirs[floor], atol=1e-4)


def test_far_plane_clips_like_the_rasterizer(scenes):
    sc, rs = scenes("sphere_on_floor")
    c = sc.camera
    cam = Camera(c.eye, c.target, c.up, c.fov_y_deg, near=0.1, far=1.0, width=16, height=16)
    r = trace_ao(rs, cam, 1.0, samples=8)
    assert not r["hit"].any() and np.all(r["ao"] == 1.0) and r["rays"] == 0
