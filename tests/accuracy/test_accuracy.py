"""GPU HBAO / GTAO against closed-form AO, and the rasterised G-buffer against
the ray-traced one (docs/validation.md describes the estimands and closed forms).

Setting: many directions and steps, no randomisation, no bias, no blur
(``ACCURATE`` below), so what is left is the error of screen-space AO itself:

* HBAO (attenuation on) against the analytic ``'uniform'`` estimand with
  ``W(t) = 1 - t^2/R^2``;
* GTAO (attenuation off) against the analytic ``'cosine'`` estimand with a
  hard radius R.

Pixels scored (everything else is excluded, for the reason given):

* the closed form covers the point (``analytic`` is finite) and the
  rasterised and traced G-buffers both hit;
* **screen space sees every occluder**: from each pixel 64 hemisphere rays
  are traced to their first hit or to R; the points at 1/4, 1/2, 3/4 and all
  of each segment must project inside the image (else the occluder, or the
  absence of one, is off-screen) and must not lie behind the depth buffer
  (else it is hidden: the heightfield that screen space assumes fills the
  gap, e.g. the floor under the sphere's overhang);
* **the projected radius is not clamped** (``max_radius_px`` is set far
  above the image, so only the image-diagonal clamp could act) and is at
  least 4 px (below that the horizon is resolved by <= 4 texels and the
  march is a coarse Riemann sum);
* **no silhouette or crease** within 2 px (the face normal is the same over
  the 5 x 5 neighbourhood): at a crease the first samples straddle the
  other face, and at a silhouette the background/foreground step is an
  occluder screen space cannot place.

The groove scene has a formula only at R = inf, where its occluders run off
the image along the groove (every pixel would be excluded), so it is not
scored here; the benchmark reports it.
"""

from __future__ import annotations

import math

import embreex  # noqa: F401  (the test extra's dependency; fail, don't skip)
import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.params import Projection, gpu_constants
from hbao_wgpu.settings import Settings
from hbao_wgpu.validation import closed_form as cf
from hbao_wgpu.validation import twin
from hbao_wgpu.validation.raytrace import RayScene, trace_gbuffer
from hbao_wgpu.validation.sampling import hammersley, hemisphere_directions, offset_origins, orthonormal_basis, to_world

from helpers import ACCURATE as _ACCURATE
from helpers import ESTIMATORS, REPO

SIZE = 128
RADIUS = 1.0
ACCURATE = _ACCURATE.replace(radius=RADIUS)
VIS_RAYS = 64
EDGE_PX = 2
MIN_R_PX = 4.0


def _project(camera, pts):
    """World points (..., 3) -> (col, row) float pixel coords and view depth, through
    the camera's own projection (perspective, off-centre or orthographic)."""
    v = camera.view_np()
    pv = pts @ v[:3, :3].T + v[:3, 3]
    depth = -pv[..., 2]
    m = camera.exact_projection().matrix()
    w = pv @ m[3, :3] + m[3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (pv @ m[0, :3] + m[0, 3]) / w
        t = (pv @ m[1, :3] + m[1, 3]) / w
    return (s + 1.0) * 0.5 * camera.width, (1.0 - t) * 0.5 * camera.height, depth


def _ortho(sc):
    """The wall seen by an orthographic camera from the same eye, half height 1.5 (the
    60-degree view spans 1.73 at the target's distance)."""
    c = sc.camera
    cam = hb.Camera.orthographic(
        half_height=1.5, eye=c.eye, target=c.target, near=c.near, far=c.far, width=SIZE, height=SIZE
    )
    return sc._replace(camera=cam)


def _off_centre(sc):
    """The corner seen with the principal point off the image centre (fx = fy: with
    fx != fy the march's directions are spread evenly in pixels, not in view angle,
    which adds a bias of its own; tests/gpu/test_projections.py covers fx != fy)."""
    c = sc.camera
    f = SIZE / (2.0 * math.tan(math.radians(30.0)))
    cam = hb.Camera.from_intrinsics(f, f, 0.42 * SIZE, 0.58 * SIZE, SIZE, SIZE, c.eye, c.target, c.up, c.near, c.far)
    return sc._replace(camera=cam)


# The closed-form scenes scored, with two seen through the other projections.
SCENES = {
    "sphere_on_floor": lambda: cf.ALL_SCENES["sphere_on_floor"](size=SIZE),
    "wall": lambda: cf.ALL_SCENES["wall"](size=SIZE),
    "corner": lambda: cf.ALL_SCENES["corner"](size=SIZE),
    "wall_ortho": lambda: _ortho(cf.ALL_SCENES["wall"](size=SIZE)),
    "corner_off_centre": lambda: _off_centre(cf.ALL_SCENES["corner"](size=SIZE)),
}


def _neighbourhood(a, r, fn, fill):
    """fn-reduce a (H, W) array over its (2r+1)^2 neighbourhood (outside = fill)."""
    h, w = a.shape
    p = np.pad(a, r, constant_values=fill)
    out = a.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out = fn(out, p[r + dy : r + dy + h, r + dx : r + dx + w])
    return out


def screen_visible(rs: RayScene, camera, gb, radius, rays=VIS_RAYS, seed=3):
    """(H, W) bool: every hemisphere ray segment (to its hit or to R) stays
    on-screen and in front of the depth buffer at 4 points along it."""
    hit = gb["hit"]
    idx = np.flatnonzero(hit.ravel())
    p = gb["position_world"].reshape(-1, 3)[idx]
    n = gb["normal_world"].reshape(-1, 3)[idx]
    rng = np.random.default_rng(seed)
    u1, u2 = hammersley(0, rays, rays)
    shift = rng.random((len(idx), 2))
    x, y, z = hemisphere_directions((u1 + shift[:, :1]) % 1.0, (u2 + shift[:, 1:]) % 1.0, "uniform")
    t_, b_ = orthonormal_basis(n)
    dirs = to_world(x, y, z, t_[:, None], b_[:, None], n[:, None])
    # Off the surface as trace_ao moves its rays (~6e-4 here).
    org = offset_origins(p, n, camera.eye)[:, None, :]
    dist = rs.distance(
        np.ascontiguousarray(np.broadcast_to(org, dirs.shape).reshape(-1, 3), np.float32),
        np.ascontiguousarray(dirs.reshape(-1, 3), np.float32),
        np.full(dirs.shape[0] * rays, radius, np.float32),
    ).reshape(len(idx), rays)
    seg = np.minimum(dist.astype(np.float64), radius)
    depth = np.where(hit, gb["depth_view"].astype(np.float64), np.inf)  # background hides nothing
    deepest = _neighbourhood(depth, 1, np.maximum, np.inf)  # 1 px slack for the texel footprint
    ok = np.ones(len(idx), bool)
    H, W = hit.shape
    for f in (0.25, 0.5, 0.75, 1.0):
        pts = org + (f * seg * (1.0 - 1e-3))[..., None] * dirs
        col, row, d = _project(camera, pts)
        inside = (col >= 0) & (col < W) & (row >= 0) & (row < H) & (d > 0)
        ci = np.clip(np.floor(col), 0, W - 1).astype(int)
        ri = np.clip(np.floor(row), 0, H - 1).astype(int)
        hidden = d > deepest[ri, ci] * (1.0 + 1e-3) + 1e-4
        ok &= np.all(inside & ~hidden, axis=1)
    out = np.zeros(H * W, bool)
    out[idx] = ok
    return out.reshape(H, W)


@pytest.fixture(scope="module")
def cases(renderer):
    return build_cases(renderer)


def build_cases(renderer):
    """Per scene: the traced G-buffer, the exclusion masks and both renders."""
    out = {}
    for name, make in SCENES.items():
        sc = make()
        rs = RayScene(sc.mesh)
        gb = trace_gbuffer(rs, sc.camera)
        p = gpu_constants(ACCURATE, Projection.from_camera(sc.camera), SIZE, SIZE)
        depth = np.where(gb["hit"], gb["depth_view"], np.inf)
        r_px = RADIUS * float(p["proj_scale"]) / (np.where(gb["hit"], 1.0, np.inf) if p["ortho"] else depth)
        nrm = gb["normal_world"]
        same = np.ones(gb["hit"].shape, bool)
        for dy in range(-EDGE_PX, EDGE_PX + 1):
            for dx in range(-EDGE_PX, EDGE_PX + 1):
                sh = np.roll(np.roll(nrm, dy, 0), dx, 1)
                same &= np.einsum("ijk,ijk->ij", nrm, sh) > 0.999
        border = np.zeros_like(same)
        border[EDGE_PX:-EDGE_PX, EDGE_PX:-EDGE_PX] = True
        masks = {
            "hit": gb["hit"],
            "visible": screen_visible(rs, sc.camera, gb, RADIUS),
            "radius": (r_px >= MIN_R_PX) & (r_px <= math.hypot(SIZE, SIZE)),
            "edges": same & border,
        }
        renders = {}
        for est, (estimand, att) in ESTIMATORS.items():
            res = renderer.render(
                sc.mesh, sc.camera, ACCURATE.replace(estimator=est, attenuation=att), intermediates=True
            )
            exact = sc.analytic(gb["position_world"], gb["normal_world"], RADIUS, estimand, att)
            renders[est] = (res, exact)
        out[name] = dict(scene=sc, gb=gb, masks=masks, renders=renders)
    return out


# (scene, estimator) -> (max |mean error|, max mean |error|, max p95 |error|)
# measured on lavapipe at 128 x 128 (see the comment below the table).
TOL = {
    ("sphere_on_floor", "hbao"): (0.01, 0.015, 0.04),
    ("sphere_on_floor", "gtao"): (0.01, 0.015, 0.04),
    ("wall", "hbao"): (0.01, 0.015, 0.04),
    ("wall", "gtao"): (0.01, 0.015, 0.04),
    ("corner", "hbao"): (0.01, 0.015, 0.04),
    ("corner", "gtao"): (0.01, 0.015, 0.04),
    ("wall_ortho", "hbao"): (0.01, 0.015, 0.04),
    ("wall_ortho", "gtao"): (0.01, 0.015, 0.04),
    ("corner_off_centre", "hbao"): (0.01, 0.015, 0.04),
    ("corner_off_centre", "gtao"): (0.01, 0.015, 0.04),
}
# Why these numbers: with 32 directions (16 slices) the azimuthal quadrature
# of these smooth integrands errs by < 1e-3; with 32 steps over the projected
# radius the horizon is found to within one step (r_px / 32, about 1 texel
# here), so an occluder at distance a is seen at an elevation off by ~ step /
# a, more within a few texels of the occluder; float32 depth and the
# snapped-sample plane correction add < 1e-3.  Measured (lavapipe): mean error
# +0.005 (wall) / +0.009 (corner) for HBAO, +0.004 / +0.005 for GTAO, p95 <=
# 0.016, unchanged at 64 directions x 64 steps: a residual bias of the
# screen-space integration (elevation from the view plane, slices about the
# view vector), not sampling noise, and deterministic (no randomisation).  So
# the mean error (bias) must stay under 0.01, the mean |error| under 0.015 and
# 95% of the pixels under 0.04.  A GTAO that corrects snapped samples without
# staying in the slice plane, or sums the slices without their Jacobian weight,
# is off by -0.017 in the mean over the sphere scene's hit pixels and gives AO 0.94
# on an open flat floor: both fail the mean bound.  A wrong estimand (uniform vs
# cosine differ by up to 0.17 on the sphere's floor) or a wrong radius (W off by a
# factor) fails these too; test_wrong_estimand_fails checks that on the same pixels.
# The same bounds hold through the other projections (wall_ortho: an orthographic
# camera from the wall's eye; corner_off_centre: the principal point at (0.42, 0.58)
# of the image): measured mean error +0.003 (HBAO and GTAO, orthographic: parallel
# rays take the off-axis part of the bias away) and +0.009 / +0.005 (off-centre: the
# corner sits farther off the optical axis, where the view-plane elevation errs
# more), p95 <= 0.017.


def _scored(case):
    m = case["masks"]
    return m["hit"] & m["visible"] & m["radius"] & m["edges"]


@pytest.mark.parametrize("name,est", list(TOL), ids=[f"{a}-{b}" for a, b in TOL])
def test_gpu_matches_closed_form(cases, name, est, save_failure_images):
    case = cases[name]
    res, exact = case["renders"][est]
    keep = _scored(case) & np.isfinite(exact)
    # Enough pixels remain for the test to mean something.
    assert keep.sum() >= 0.08 * SIZE * SIZE, {k: int(v.sum()) for k, v in case["masks"].items()}
    err = res.raw_ao.astype(np.float64)[keep] - exact[keep]
    stats = (abs(err.mean()), np.abs(err).mean(), np.percentile(np.abs(err), 95))
    tol = TOL[(name, est)]
    if not all(s <= t for s, t in zip(stats, tol, strict=False)):
        save_failure_images(
            gpu=res.raw_ao,
            exact=np.nan_to_num(exact, nan=1.0),
            diff=np.where(keep, res.raw_ao - np.nan_to_num(exact), 0.0),
        )
    assert all(s <= t for s, t in zip(stats, tol, strict=False)), (name, est, int(keep.sum()), stats, tol)


def test_wrong_estimand_fails(cases):
    """The tolerances discriminate: HBAO scored against the cosine estimand
    (and GTAO against the uniform one) fails them on the wall and corner (on
    the sphere scene the scored pixels are nearly open, where both agree)."""
    for (name, est), (estimand, att) in ((k, ESTIMATORS[k[1]]) for k in TOL if k[0] != "sphere_on_floor"):
        case = cases[name]
        gb = case["gb"]
        other = "cosine" if estimand == "uniform" else "uniform"
        wrong = case["scene"].analytic(gb["position_world"], gb["normal_world"], RADIUS, other, att)
        res, _ = case["renders"][est]
        keep = _scored(case) & np.isfinite(wrong)
        err = res.raw_ao.astype(np.float64)[keep] - wrong[keep]
        tol = TOL[(name, est)]
        assert abs(err.mean()) > tol[0] or np.abs(err).mean() > tol[1] or np.percentile(np.abs(err), 95) > tol[2], (
            name,
            est,
            err.mean(),
        )


def test_excluded_pixels_are_where_screen_space_fails(cases):
    """Exclusions are not cosmetic: on the pixels the visibility rule drops
    (off-screen or hidden occluders), the worst errors are much larger than on
    the kept ones (the dropped set also holds open floor, error ~0, so the
    mean says little; the 99th percentile is the occluders screen space missed)."""
    for name in ("wall", "corner"):
        case = cases[name]
        m = case["masks"]
        res, exact = case["renders"]["hbao"]
        base = m["hit"] & m["radius"] & m["edges"] & np.isfinite(exact)
        kept, dropped = base & m["visible"], base & ~m["visible"]
        assert dropped.sum() > 100, name
        e_kept = np.percentile(np.abs(res.raw_ao - exact)[kept], 99)
        e_dropped = np.percentile(np.abs(res.raw_ao - exact)[dropped], 99)
        assert e_dropped > 3 * e_kept, (name, e_kept, e_dropped)


# --------------------------------------------------------------------------
# G-buffer: rasterised against ray traced


@pytest.mark.parametrize("encoding", ["linear", "ogl"])
def test_rasterised_gbuffer_matches_ray_traced(renderer, encoding):
    sc = cf.sphere_on_floor(size=SIZE)
    gb = trace_gbuffer(RayScene(sc.mesh), sc.camera)
    s = ACCURATE.replace(depth_encoding=encoding)
    res = renderer.render(sc.mesh, sc.camera, s, intermediates=True)
    p = gpu_constants(s, Projection.from_camera(sc.camera), SIZE, SIZE)
    g = res.gbuffer
    bg = twin.is_background(g)
    # Silhouettes and triangle edges: a pixel whose 3x3 neighbourhood mixes
    # hit and miss or two triangles is excluded: coverage at an edge is a tie,
    # and the rasteriser's normal comes from derivatives over a 2x2 quad that
    # may straddle the neighbouring face (1.4 deg off on the icosphere).
    hit = gb["hit"]
    nrm = gb["normal_view"].astype(np.float64)
    face = gb["face_index"]
    interior = hit.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            interior &= np.roll(np.roll(face, dy, 0), dx, 1) == face
    interior[[0, -1], :] = False
    interior[:, [0, -1]] = False
    # Coverage agrees everywhere but on silhouette pixels.
    edge = _neighbourhood(hit, 1, np.logical_or, False) != _neighbourhood(hit, 1, np.logical_and, True)  # mixed 3x3
    assert np.all((~bg == hit) | edge)
    assert interior.sum() > 0.5 * SIZE * SIZE
    pos = twin.reconstruct(g, p, encoding).astype(np.float64)[interior]
    ref = gb["position_view"].astype(np.float64)[interior]
    depth = gb["depth_view"].astype(np.float64)[interior]
    if encoding == "linear":
        # float32 depth (relative 6e-8) and the rasteriser's interpolation
        # of it: a few ulps; 1e-5 relative is 100 ulps.
        tol = 1e-5 * depth
    else:
        # d = 0.5 + 0.5 (p22 z + p23) / -z in float32 (ulp 6e-8 near 1):
        # dz/dd = 2 z^2 / |p23|, so a 16-ulp depth error moves z by this much.
        tol = 16 * 2.0**-24 * 2.0 * depth**2 / abs(float(p["p23"])) + 1e-5 * depth
    err = np.linalg.norm(pos - ref, axis=1)
    assert np.all(err <= tol), (err.max(), np.max(err / tol))
    # Normals: the face normal from screen-space derivatives (gbuffer.wgsl)
    # against the exact face normal: float32 cross products of positions a
    # pixel apart; 1e-3 rad is the error of a 1e-3 relative position error.
    n_gpu = g[..., :3].astype(np.float64)[interior]
    n_ref = nrm[interior]
    cosang = np.einsum("ij,ij->i", n_gpu, n_ref) / np.linalg.norm(n_gpu, axis=1)
    assert np.all(cosang >= math.cos(1e-3)), np.degrees(np.arccos(cosang.min()))


# --------------------------------------------------------------------------
# the twin marks background as the shaders do


def test_twin_linearised_depth_marks_background_like_the_shaders():
    """linearize_depth.wgsl: z = 0 where dot(n, n) < 0.25, the view z elsewhere; the
    blur then keeps z == 0 texels at 1 and never averages them in."""
    cam = cf.wall(size=8).camera.with_size(6, 4)
    s = Settings(depth_encoding="linear", blur="gaussian", blur_passes=1)
    p = gpu_constants(s, Projection.from_camera(cam), 6, 4)
    g = np.zeros((4, 6, 4), np.float32)
    g[..., 2] = 1.0
    g[..., 3] = np.linspace(1.0, 3.0, 24, dtype=np.float32).reshape(4, 6)
    g[0, 0, :3] = 0.0  # the clear value
    g[1, 2, :3] = (0.0, 0.0, 0.49)  # dot = 0.2401 < 0.25: background
    g[2, 3, :3] = (0.0, 0.0, 0.51)  # dot = 0.2601: a surface
    z = twin.linearize_depth(g, p, "linear")
    assert z.dtype == np.float32 and z.shape == (4, 6)
    bg = np.zeros((4, 6), bool)
    bg[0, 0] = bg[1, 2] = True
    assert np.all(z[bg] == 0) and np.all(z[~bg] < 0)
    np.testing.assert_array_equal(z[~bg], twin.view_z(p, g[..., 3], "linear")[~bg])
    # A background AO value of 0 would darken its neighbours if it were averaged in.
    ao = np.where(bg, 0.0, 0.6).astype(np.float32)
    out = twin.blur(ao, g, p, s)
    assert np.all(out[bg] == 1.0)
    np.testing.assert_allclose(out[~bg], 0.6, rtol=1e-6)  # renormalised weights of equal values


# --------------------------------------------------------------------------
# quality presets and the benchmark


BENCH_SCRIPT = REPO / "benchmarks" / "accuracy_vs_time.py"
# The committed results of the full benchmark run, which a --quick run must not touch.
COMMITTED = [REPO / "benchmarks" / "results" / f"accuracy_vs_time.{ext}" for ext in ("json", "csv", "md")] + [
    REPO / "docs" / "img" / "pareto.png"
]


def _benchmark_module():
    """benchmarks/accuracy_vs_time.py as a module (a source checkout only)."""
    import importlib.util

    if not BENCH_SCRIPT.exists():
        pytest.skip("benchmarks/ not shipped with this install")
    spec = importlib.util.spec_from_file_location("accuracy_vs_time", BENCH_SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_presets():
    from hbao_wgpu.settings import PRESETS

    assert Settings.preset("custom") == Settings()
    assert Settings.preset("HIGH") == Settings.preset("high")
    with pytest.raises(ValueError, match="preset"):
        Settings.preset("extreme")
    assert {"low", "medium", "high", "ultra"} < set(PRESETS)
    # Overrides win, the rest of the preset stays.
    s = Settings.preset("ultra", steps=3, radius=2.0, resolution="quarter")
    assert (s.steps, s.radius, s.resolution) == (3, 2.0, "quarter")
    assert s.directions == Settings.preset("ultra").directions


def test_presets_are_what_the_committed_benchmark_measured():
    """The presets come from the corpus run (benchmarks/corpus_accuracy.py): its committed
    results rendered each preset as PRESETS defines it (a changed preset needs the run
    again), and there each step up, low to ultra, is more accurate on the tuning part, on
    average over its images, at 256 x 256 and 512 x 512 with both estimators (the presets'
    definition: a ladder; issue #25 asks 5 % a step, docs/accuracy-corpus.md has the gains)."""
    import json

    from hbao_wgpu.settings import PRESETS

    path = REPO / "benchmarks" / "results" / "corpus_accuracy.json"
    if not path.exists():
        pytest.skip("benchmarks/results not shipped with this install")
    data = json.loads(path.read_text())
    names = ["low", "medium", "high", "ultra"]
    assert data["meta"]["presets"] == {n: PRESETS[n] for n in names}
    summ = {(s["split"], s["kind"], s["size"], s["estimator"], s["setting"]): s for s in data["summary"]}
    for size in ("256", "512"):
        for est in ("hbao", "gtao"):
            own = [summ["tuning", "all", size, est, f"{n} L{PRESETS[n].get('layers', 1)}"] for n in names]
            maes = [r["mae"] for r in own]
            assert maes == sorted(maes, reverse=True) and len(set(maes)) == len(maes), (size, est, maes)


def test_benchmark_writes_the_committed_results_only_for_the_full_run(tmp_path, monkeypatch):
    """Without --out-dir only the full default run goes to the committed files; --quick
    and every partial run go to a new temporary folder; --out-dir goes where it says."""
    import tempfile

    mod = _benchmark_module()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    full = mod.run_plan(mod.parse_args([]))
    assert full["full_run"] and mod.destinations(None, True) == (COMMITTED[0].parent, COMMITTED[3])
    assert mod.run_plan(mod.parse_args(["--size", "512", "--reps", "3"]))["full_run"]  # the defaults, spelt out
    for argv in (["--quick"], ["--only", "d8"], ["--scenes", "demo"], ["--size", "256"], ["--truth-samples", "64"]):
        plan = mod.run_plan(mod.parse_args(argv))
        assert not plan["full_run"], argv
        out, plot = mod.destinations(None, plan["full_run"])
        assert out.parent == tmp_path and out.is_dir() and plot.parent == out, argv
    assert mod.destinations(str(tmp_path / "x"), True) == (tmp_path / "x", tmp_path / "x" / "pareto.png")


def test_cli_preset_flag_and_overrides():
    from hbao_wgpu.cli import build_parser, settings_from_args
    from hbao_wgpu.framing import radius_defaults

    ap = build_parser()
    rel = radius_defaults({})  # the CLI's radius without --radius: a fraction of the scene (a preset sets none)
    assert settings_from_args(ap.parse_args(["render", "--preset", "low"])) == Settings.preset("low", **rel)
    s = settings_from_args(ap.parse_args(["render", "--preset", "Ultra", "--steps", "5", "--no-rotate"]))
    assert s == Settings.preset("ultra", steps=5, rotate=False, **rel)
    s = settings_from_args(ap.parse_args(["render", "--preset", "high", "--radius", "2"]))
    assert s == Settings.preset("high", radius=2.0)  # a radius alone stays in view units
    assert settings_from_args(ap.parse_args(["render"])) == Settings(**rel)
    with pytest.raises(SystemExit):
        ap.parse_args(["render", "--preset", "extreme"])


def _digests(paths) -> dict:
    import hashlib

    return {p: (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns) for p in paths if p.exists()}


def test_benchmark_quick_smoke(renderer, tmp_path):
    """benchmarks/accuracy_vs_time.py --quick (no --out-dir) writes its four outputs into
    a new temporary folder, leaves the committed results as they are, and records its
    command line and adapter in each output; low resolutions run through the renderer."""
    import json
    import os
    import subprocess
    import sys

    from PIL import Image

    if not BENCH_SCRIPT.exists():
        pytest.skip("benchmarks/ not shipped with this install")
    before = _digests(COMMITTED)
    r = subprocess.run(
        [sys.executable, str(BENCH_SCRIPT), "--quick"],
        capture_output=True,
        text=True,
        timeout=600,  # ~40 s on lavapipe with 2 busy cores
        env={**os.environ, "XDG_RUNTIME_DIR": "/tmp", "TMPDIR": str(tmp_path)},
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert _digests(COMMITTED) == before, "a --quick run changed the committed results"
    (out,) = tmp_path.glob("accuracy_vs_time_*")
    assert "adapter:" in r.stdout and str(out) in r.stdout
    data = json.loads((out / "accuracy_vs_time.json").read_text())
    meta = data["meta"]
    assert meta["adapter"] and meta["quick"] and not meta["full_run"] and "--quick" in meta["command"]
    assert len(meta["loadavg_start"]) == 3
    rows = data["rows"]
    assert {x["scene"] for x in rows} == {"demo", "sphere_on_floor", "corner", "city"}
    assert {x["estimator"] for x in rows} == {"hbao", "gtao"} and {x["method"] for x in rows} == {"gpu", "raytrace"}
    assert all(math.isfinite(x["mae"]) and 0 <= x["mae"] <= x["rmse"] + 1e-12 for x in rows)
    gpu = [x for x in rows if x["method"] == "gpu"]
    assert {x["resolution"] for x in gpu} == {"full", "half", "quarter"}
    low = {x["setting"]: x["resolution"] for x in gpu if x["setting"].split()[:2] == ["preset", "low"]}
    own = Settings.preset("low").for_size(meta["size"], meta["size"]).resolution  # 'auto' by the run's size
    at = {lbl: res for lbl, res in low.items() if "+" not in lbl}  # the variant rows stay at the preset's own
    assert all(res == own for lbl, res in low.items() if "+" in lbl) and "preset low +L2" in low
    assert sorted(at.values()) == sorted(["full", "half", "quarter"]) and at["preset low"] == own
    if renderer.has_timestamps:
        for x in gpu:
            low = x["resolution"] != "full"
            t = x["pass_ms"]
            assert t["hbao"] > 0 and ("downsample" in t) == low and ("upsample" in t) == low, x
            # every pass is in exactly one group: G-buffer, AO pass or blur
            assert x["gpu_ms"] == pytest.approx(sum(t.values()))
            assert x["gpu_ms"] == pytest.approx(x["gbuffer_ms"] + x["ao_ms"] + x["blur_ms"])
            assert x["ao_ms"] >= t["hbao"] and x["gbuffer_ms"] >= t["gbuffer"]
            # the peel runs for two layers and for the automatic choice, whatever it chooses
            peeled = x["layers_used"] == 2 or x["layers"] == "auto"
            assert (x["layer2_ms"] > 0) == peeled and ("gbuffer_peel" in t) == peeled, x
    assert data["presets"]
    csv_lines = (out / "accuracy_vs_time.csv").read_text().splitlines()
    assert len(csv_lines) == len(rows) + 1 and csv_lines[0].startswith("command,adapter,")
    assert all("--quick" in line for line in csv_lines[1:])
    md = (out / "accuracy_vs_time.md").read_text()
    assert "| setting |" in md and meta["command"] in md and meta["adapter"] in md and "Load average" in md
    png = Image.open(out / "pareto.png")
    assert png.size[0] > 1000 and png.info.get("Description") == meta["command"]
