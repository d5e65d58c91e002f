"""Settings.layers = 2 against truth where screen space cannot see the occluder.

* The floor beside a sphere seen from above (closed form: validation/closed_form.py
  sphere_on_floor, the sphere_floor_ao formula): near the contact the occluder is the
  sphere's lower half, hidden from the camera by its upper half.  One layer marches
  over the upper half only and misses most of that occlusion; the peeled layer holds
  the lower half.
* A thin panel in front of a wall, within the radius (ray-traced truth: trace_ao):
  the halo on the wall.  One layer's horizon counts the gap under the panel as
  occluded; with two layers HBAO marches sectors (wgsl/hbao.wgsl, "Two layers"), the
  panel a thin segment before the wall (layer 2, a front face), so the gap stays open.

The same accurate settings as tests/accuracy/test_accuracy.py (no randomisation, no
bias, no blur, many directions and steps), at 96 x 96.  Run with -s to see the numbers.
"""

from __future__ import annotations

import embreex  # noqa: F401  (the test extra's dependency; fail, don't skip)
import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.validation import closed_form as cf
from hbao_wgpu.validation.raytrace import RayScene, trace_ao, trace_gbuffer

from helpers import ACCURATE, ESTIMATORS

SIZE = 96


def _errors(renderer, mesh, cam, truth, keep, settings):
    """(mean error, mean |error|) of the raw AO with 1 and 2 layers on the pixels `keep`."""
    out = {}
    for layers in (1, 2):
        ao = renderer.render(mesh, cam, settings.replace(layers=layers), intermediates=True).raw_ao
        e = ao[keep].astype(np.float64) - truth[keep]
        out[layers] = (float(e.mean()), float(np.abs(e).mean()))
    return out


# Floor points at 1 < d < 1.5 from the sphere's axis, camera 80 degrees above the
# floor.  Measured (lavapipe, 400 pixels): mean error / mean |error|
#   HBAO: 1 layer +0.069 / 0.069, 2 layers -0.005 / 0.005 (sectors; the horizon march
#         of two layers gave -0.015 / 0.019)
#   GTAO: 1 layer +0.190 / 0.190, 2 layers -0.009 / 0.025 (horizon)
# (at 35 degrees: HBAO +0.030 -> +0.001, GTAO +0.049 -> -0.016; at 1.5 < d < 2 both
# layers agree within 0.01: there the visible upper half is the horizon already).
# Bounds: one layer must miss occlusion (mean > ONE_MIN: else the scene does not
# test the second layer); two layers within TWO_MAX of the closed form and at most
# half the one-layer |error|.  What is left with two layers is the horizon's
# quadrature over 32 steps near a curved occluder (test_accuracy.py's bounds, 0.01
# in the mean, plus the texels of the sphere's rim where layer 2 is its inside
# less than 0.5 R behind and so skipped).
ONE_MIN = {"hbao": 0.04, "gtao": 0.12}
TWO_MAX = {"hbao": (0.03, 0.03), "gtao": (0.03, 0.04)}  # (|mean error|, mean |error|)


@pytest.mark.parametrize("est", list(ESTIMATORS))
def test_second_layer_finds_the_hidden_half_of_the_sphere(renderer, est):
    sc = cf.sphere_on_floor(size=SIZE)
    cam = hb.Camera.orbit((0.0, 0.6, 0.0), 6.0, 30.0, 80.0, width=SIZE, height=SIZE)
    estimand, att = ESTIMATORS[est]
    gb = trace_gbuffer(RayScene(sc.mesh), cam)
    exact = sc.analytic(gb["position_world"], gb["normal_world"], 1.0, estimand, att)
    p = gb["position_world"]
    d = np.hypot(p[..., 0], p[..., 2])
    keep = gb["hit"] & (np.abs(p[..., 1]) < 1e-3) & np.isfinite(exact) & (d > 1.0) & (d < 1.5)
    assert keep.sum() >= 200, keep.sum()
    err = _errors(renderer, sc.mesh, cam, exact, keep, ACCURATE.replace(estimator=est, attenuation=att))
    print(f"\nsphere floor near contact, {est}: 1 layer {err[1]}, 2 layers {err[2]} (mean error, mean |error|)")
    assert err[1][0] > ONE_MIN[est], err
    assert abs(err[2][0]) <= TWO_MAX[est][0] and err[2][1] <= TWO_MAX[est][1], err
    assert err[2][1] <= 0.5 * err[1][1], err


def _quad(corners):
    return trimesh.Trimesh(np.array(corners, float), [[0, 1, 2], [0, 2, 3]], process=False)


# Wall points within 1.5 of the panel's centre (x, y), panel 1 x 1 at 0.6 in front
# of the wall (more than layer_separation = 0.5 R, so the wall behind the panel is in
# layer 2; at a gap of 0.3 it is skipped and layer 2 is empty there).  Measured
# (lavapipe, 2650 pixels, 256 rays: standard error 0.002), mean error / mean |error|:
# 1 layer -0.036 / 0.036 (the horizon takes the gap under the panel as occluded);
# 2 layers -0.0145 / 0.0145 (the panel, of zero thickness, taken 0.2 R thick:
# params.THIN_LAYER, which the accuracy scenes' thin closed boxes measured best at;
# 0.1 R gave -0.005 here; the horizon march of two layers gave -0.036 too).  Bounds:
# one layer too dark by more than 0.025 (else the scene does not test thickness), two
# layers within 0.02 of the truth in the mean and in mean |error| (the measurement
# plus 0.005: the quadrature of 32 bins and 32 steps over the panel's edge, the
# truth's 0.002 standard error) and at most half the one-layer mean |error|.
@pytest.mark.parametrize("est", ["hbao"])
def test_thin_panel_halo_against_ray_tracing(renderer, est):
    big = 50.0
    wall = _quad([[-big, -big, 0], [big, -big, 0], [big, big, 0], [-big, big, 0]])
    panel = _quad([[-0.5, -0.5, 0.6], [0.5, -0.5, 0.6], [0.5, 0.5, 0.6], [-0.5, 0.5, 0.6]])
    mesh = trimesh.util.concatenate([wall, panel])
    cam = hb.Camera(eye=(1.5, 1.0, 4.0), target=(0.0, 0.0, 0.0), near=0.1, far=50, width=SIZE, height=SIZE)
    estimand, att = ESTIMATORS[est]
    tr = trace_ao(mesh, cam, 1.0, samples=256, estimand=estimand, attenuation=att)
    p = tr["gbuffer"]["position_world"]
    keep = tr["hit"] & (np.abs(p[..., 2]) < 1e-3) & (np.maximum(np.abs(p[..., 0]), np.abs(p[..., 1])) < 1.5)
    assert keep.sum() >= 1000, keep.sum()
    err = _errors(renderer, mesh, cam, tr["ao"].astype(np.float64), keep, ACCURATE.replace(estimator=est))
    g2 = renderer.render(mesh, cam, ACCURATE.replace(layers=2), intermediates=True).gbuffer2
    on_panel = tr["hit"] & (np.abs(p[..., 2] - 0.6) < 1e-3)
    assert (np.sum(g2[..., :3] ** 2, -1)[on_panel] > 0.25).mean() > 0.9, "the wall behind the panel is in layer 2"
    print(f"\nthin panel halo, {est}: 1 layer {err[1]}, 2 layers {err[2]} (mean error, mean |error|)")
    assert err[1][0] < -0.025, err
    assert abs(err[2][0]) <= 0.02 and err[2][1] <= 0.02, err
    assert err[2][1] <= 0.5 * err[1][1], err
