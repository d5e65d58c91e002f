"""Settings.guard_band against ray-traced truth: the groove (validation/closed_form.py
groove) runs along the view off the image, so the occluders of the pixels at its
border lie beyond the frame; with the band they are in the G-buffer and count.

The accurate settings of tests/accuracy/test_accuracy.py (no randomisation, no bias,
no blur, many directions and steps) with R = 1 and the pixel clamp at 64 px, at 96 x 96;
truth: trace_ao with 256 samples.  Run with -s to see the numbers.
"""

from __future__ import annotations

import embreex  # noqa: F401  (the test extra's dependency; fail, don't skip)
import numpy as np
import pytest

from hbao_wgpu.validation import closed_form as cf
from hbao_wgpu.validation.raytrace import trace_ao

from helpers import ACCURATE, ESTIMATORS

SIZE = 96
BORDER = 8  # the border strip scored, pixels (1/12 of the image, as the benchmark's size / 16 at 128)
SAMPLES = 256


@pytest.mark.parametrize("estimator", list(ESTIMATORS))
def test_the_band_closes_the_grooves_border_error(renderer, estimator):
    """Measured (lavapipe, 96 x 96, margins 32 and 64 px): HBAO border mean |e| 0.031 ->
    0.016 with band 0.5 (0.016 with 1), GTAO 0.035 -> 0.009; the interior improves too
    (0.025 -> 0.023, 0.017 -> 0.012: its pixels near the strip march past it).  The
    bounds: the band must remove at least 40 % of the border error and must not worsen
    the interior by more than 0.003.  Slack for the truth's noise: per-pixel standard
    error <= 0.5 / sqrt(256) = 0.03, so its mean over the ~2800 border pixels moves by
    ~6e-4 (a few % of the ratio) and over the interior by ~3e-4; the GPU is deterministic."""
    sc = cf.groove(size=SIZE)
    estimand, att = ESTIMATORS[estimator]
    truth = trace_ao(sc.mesh, sc.camera, 1.0, samples=SAMPLES, estimand=estimand, attenuation=att, seed=3)
    s = ACCURATE.replace(radius=1.0, max_radius_px=64.0, estimator=estimator, attenuation=att)
    strip = np.ones((SIZE, SIZE), bool)
    strip[BORDER:-BORDER, BORDER:-BORDER] = False
    hit = truth["hit"]
    err = {}
    for band in (0.0, 0.5, 1.0):
        res = renderer.render(sc.mesh, sc.camera, s.replace(guard_band=band))
        e = np.abs(res.ao.astype(np.float64) - truth["ao"])
        err[band] = (float(e[hit & strip].mean()), float(e[hit & ~strip].mean()), res.guard_px)
    print(estimator, err)
    (b0, i0, g0), (b5, i5, g5), (b1, _, g1) = err[0.0], err[0.5], err[1.0]
    assert g0 == 0 < g5 < g1
    assert b5 <= 0.6 * b0 and b1 <= 0.6 * b0, err
    assert abs(i5 - i0) <= 0.003 or i5 < i0, err
