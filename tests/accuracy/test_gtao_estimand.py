"""GTAO with attenuation against the estimand it estimates, ``'cosine_curved'``
(docs/validation.md, "What GTAO with attenuation estimates"): cosine-weighted
visibility along rays that bend towards the eye as the falloff W falls.

* the ray tracer's curved rays against a closed form (a floor point next to a wall,
  seen along its normal), and their segment count;
* without a falloff the estimand is ``'cosine'`` with a hard radius, bit for bit;
* GPU GTAO with attenuation matches it, and not the two other estimands, on the wall
  (closed-form scene) and on the accuracy benchmark's scenes.
"""

from __future__ import annotations

import math

import embreex  # noqa: F401  (the test extra's dependency; fail, don't skip)
import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.validation import closed_form as cf
from hbao_wgpu.validation.raytrace import CURVED, RayScene, trace_ao
from hbao_wgpu.validation.scenes import accuracy_scenes

from helpers import ACCURATE

GTAO_W = ACCURATE.replace(estimator="gtao", attenuation=True)
# The estimands GTAO with attenuation is scored against: (estimand, attenuation).
ESTIMANDS = {"curved": (CURVED, True), "cosine_w": ("cosine", True), "cosine_hard": ("cosine", False)}


def _top_down(size):
    """The wall scene seen straight down its floor, orthographically: every floor point
    sees the eye along its normal, where :func:`cf.wall_curved_ao` applies; the image
    spans 0 < z < 1.2 from the wall."""
    return hb.Camera.orthographic(
        half_height=0.6, eye=(0.0, 5.0, 0.6), target=(0.0, 0.0, 0.6), up=(0.0, 0.0, -1.0), near=0.1, far=20.0,
        width=size, height=size,
    )  # fmt: skip


@pytest.fixture(scope="module")
def wall():
    sc = cf.wall(size=64)
    return sc, RayScene(sc.mesh)


def test_curved_trace_matches_wall_closed_form(wall):
    sc, rs = wall
    n = 256
    r = trace_ao(rs, _top_down(24), 1.0, samples=n, estimand=CURVED, seed=7)
    gb = r["gbuffer"]
    floor = r["hit"] & (gb["normal_world"][..., 1] > 0.99)
    assert floor.sum() >= 0.9 * floor.size
    z = gb["position_world"][..., 2][floor]
    exact = cf.wall_curved_ao(z)
    err = r["ao"][floor].astype(np.float64) - exact
    # Per-pixel sigma: the reported stderr floored at 1/samples (test_reference.py's
    # rule: 0 where all samples agree).  Independent pixels: the mean error's sd is
    # sqrt(sum sigma^2) / N; 5 of those is a one-in-a-million false alarm.  The 16
    # straight segments bias AO by < 2e-4 (test_curve_segments_converge), added.
    sigma = np.maximum(r["stderr"][floor].astype(np.float64), 1.0 / n)
    tol = 5.0 * math.sqrt(np.sum(sigma**2)) / err.size + 2e-4
    assert abs(err.mean()) <= tol, (err.mean(), tol)
    assert math.sqrt(np.mean(err**2)) <= 1.2 * math.sqrt(np.mean(sigma**2)) + 2e-4
    # The estimands differ here by far more than that tolerance (so the test would
    # catch a tracer that traced straight rays): cosine AO with W is 0.126 more
    # occluded at c = 0.2 and 0.04 on average over these pixels, hard-radius cosine more.
    gap_w = exact - cf.wall_ao(z, "cosine", True)
    assert gap_w.mean() > 5.0 * tol and gap_w.max() > 0.12 and np.all(gap_w >= 0.0)
    assert np.all(cf.wall_ao(z, "cosine", True) >= cf.wall_ao(z, "cosine", False))


def test_curve_segments_converge(wall):
    # Same seed, same directions: the AO moves only with the curve's approximation.
    # Measured against 128 segments, straight down the floor and in the wall's own
    # perspective view: 16 (the default) 6e-5 / 1e-5 on average, at most 1 ray in 128
    # a pixel; 2 segments 2.4e-3 / 2.6e-3 and up to 12 rays (the test can fail).
    sc, rs = wall
    n = 128
    for cam in (_top_down(16), sc.camera.with_size(24, 24)):
        ao = {
            k: trace_ao(rs, cam, 1.0, samples=n, estimand=CURVED, seed=3, curve_segments=k)["ao"].astype(np.float64)
            for k in (2, 16, 128)
        }
        assert abs((ao[16] - ao[128]).mean()) <= 2e-4 and np.abs(ao[16] - ao[128]).max() <= 2.0 / n
        assert abs((ao[2] - ao[128]).mean()) > 1e-3


def test_curved_without_falloff_is_cosine(wall):
    # No falloff: the curve is the straight ray of length R (or unbounded), the same job.
    sc, rs = wall
    cam = sc.camera.with_size(8, 8)
    for radius in (1.0, math.inf):
        a = trace_ao(rs, cam, radius, samples=16, estimand=CURVED, attenuation=False, seed=5)
        b = trace_ao(rs, cam, radius, samples=16, estimand="cosine", attenuation=False, seed=5)
        assert np.array_equal(a["ao"], b["ao"]) and np.array_equal(a["stderr"], b["stderr"])
    a = trace_ao(rs, cam, math.inf, samples=16, estimand=CURVED, seed=5)
    assert a["attenuation"] is True and np.array_equal(a["ao"], b["ao"])
    # With the falloff it is another estimand (the closed form's gap, >= 0.05 near the wall).
    c = trace_ao(rs, cam, 1.0, samples=16, estimand=CURVED, seed=5)
    assert not np.array_equal(c["ao"], trace_ao(rs, cam, 1.0, samples=16, estimand="cosine", seed=5)["ao"])


def test_curved_arguments(wall):
    # The segment count is checked like every other argument (named in the error).
    sc, rs = wall
    cam = sc.camera.with_size(4, 4)
    for bad, err in ((0, ValueError), (2.5, TypeError)):
        with pytest.raises(err, match="curve_segments"):
            trace_ao(rs, cam, 1.0, samples=2, estimand=CURVED, curve_segments=bad)
    assert trace_ao(rs, cam, 1.0, samples=2, estimand=CURVED, curve_segments=1)["estimand"] == CURVED


def _errors(renderer, mesh, cam, radius, samples):
    """GPU GTAO with attenuation minus each estimand's trace, over the hit pixels:
    name -> (mean error, mean abs error)."""
    ao = renderer.render(mesh, cam, GTAO_W.replace(radius=radius), intermediates=True).raw_ao.astype(np.float64)
    rs = RayScene(mesh)
    out = {}
    for name, (estimand, att) in ESTIMANDS.items():
        tr = trace_ao(rs, cam, radius, samples=samples, estimand=estimand, attenuation=att, seed=1)
        err = ao[tr["hit"]] - tr["ao"][tr["hit"]]
        out[name] = (err.mean(), np.abs(err).mean())
    return out


def test_gtao_with_falloff_estimates_curved_on_wall(renderer):
    # 64 x 64, 128 rays a pixel (mean stderr ~0.01, stratified: ~0.003 real), every
    # hit pixel.  Measured: against curved +0.0001 / 0.0026 (mean / mean abs), against
    # cosine with W +0.022 / 0.022, against the hard radius +0.049 / 0.049.  Curved's
    # bounds, 0.005 / 0.008, are twice the measured mean abs and cover the tracer's
    # noise; the other two estimands stay >= 3 times that far off.
    sc = cf.wall(size=64)
    e = _errors(renderer, sc.mesh, sc.camera, 1.0, 128)
    assert abs(e["curved"][0]) <= 0.005 and e["curved"][1] <= 0.008, e
    assert e["cosine_w"][0] >= 0.015 and e["cosine_hard"][0] >= 0.035, e


@pytest.mark.slow
def test_gtao_with_falloff_matches_curved_on_benchmark_scenes(renderer):
    # The accuracy benchmark's scenes at 128 x 128, 256 rays a pixel (mean stderr
    # <= 0.013, stratified: a quarter of that real), every hit pixel.  Measured (mean /
    # mean abs error, GTAO with W minus each estimand; docs/validation.md):
    #   demo   curved +0.006 / 0.007, cosine with W +0.019 / 0.020, hard +0.045 / 0.045
    #   sphere curved +0.003 / 0.004, cosine with W +0.007 / 0.007, hard +0.016 / 0.016
    #   corner curved +0.001 / 0.004, cosine with W +0.038 / 0.038, hard +0.084 / 0.084
    #   city   curved +0.039 / 0.041, cosine with W +0.059 / 0.063, hard +0.137 / 0.138
    # (the city's +0.04 is the screen-space floor: hidden faces).  The tracer's seed is
    # fixed and its result does not depend on threads, so the margins cover only the
    # adapter's float differences (1e-4) and the tracer's noise against the scenes'
    # gaps: per scene, curved's mean abs error is below 0.75 of the nearer other
    # estimand's (measured at most 0.66, the city); over the scenes its mean error is
    # at most half cosine with W's (measured 0.40: the falloff's open bias is explained).
    scenes = accuracy_scenes(128)
    errs = {name: _errors(renderer, mesh, cam, radius, 256) for name, (mesh, cam, radius) in scenes.items()}
    for name, e in errs.items():
        assert e["curved"][1] < 0.75 * min(e["cosine_w"][1], e["cosine_hard"][1]), (name, e)
    mean_of = {k: np.mean([e[k][0] for e in errs.values()]) for k in ESTIMANDS}
    assert abs(mean_of["curved"]) <= 0.5 * mean_of["cosine_w"], mean_of
