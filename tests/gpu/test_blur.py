"""The blur passes against the NumPy twin, at block edges, and k Gaussian passes against one
wide kernel."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.validation import twin

from helpers import TOL, demo, twin_inputs


@pytest.mark.parametrize("blur", ["gaussian", "gaussian_wide", "bilateral"])
def test_blur_passes_match_twin(renderer, compare, blur):
    mesh, cam = demo()
    s = hb.Settings(blur=blur, blur_passes=3)
    res = renderer.render(mesh, cam, s, intermediates=True)
    p, _ = twin_inputs(cam, s)
    compare(res.ao, twin.blur(res.raw_ao, res.gbuffer, p, s), 1e-5, 1e-6, what=blur)
    # every kind is one kernel per axis: k = 3 Gaussian passes are one binomial of 13 taps
    assert res.passes.count(f"{'bilateral_' if blur == 'bilateral' else ''}blur_x") == 1


@pytest.mark.parametrize("size", [(37, 29), (61, 33), (18, 13)])
@pytest.mark.parametrize("kw", [dict(blur="gaussian", blur_passes=2), dict(blur="bilateral", blur_passes=2)])
def test_blocked_blur_matches_the_twin_at_block_edges(renderer, compare, size, kw):
    """wgsl/blur.wgsl blurs BLUR_BLOCK = 4 texels per invocation: at sizes that are no
    multiple of 4 (or of the 32-texel workgroup span) the last run of a row or column
    is short, and its missing lanes must neither be stored nor shift the others.
    Summation order is the one-texel-per-invocation shader's, so TOL["blur"] holds."""
    w, h = size
    mesh, cam = hb.demo_scene(), hb.demo_camera(w, h)
    s = hb.Settings(**kw)
    res = renderer.render(mesh, cam, s, intermediates=True)
    assert (res.raw_ao < 0.99).mean() > 0.05, "the view must show occlusion for the comparison to mean anything"
    p, _ = twin_inputs(cam, s)
    compare(res.ao, twin.blur(res.raw_ao, res.gbuffer, p, s), *TOL["blur"], what=f"{kw} {w}x{h}")


@pytest.mark.parametrize("k", [1, 2, 4, 9])
def test_k_gaussian_passes_equal_one_wide_kernel(renderer, k):
    """The 'gaussian' kernel, the binomial of 4k + 1 taps (k passes of the 5-tap kernel,
    variance 1 each, in one), against the sampled Gaussian of sigma sqrt(k)."""
    mesh, cam = demo()
    a = renderer.render(mesh, cam, hb.Settings(blur="gaussian", blur_passes=k)).ao
    b = renderer.render(mesh, cam, hb.Settings(blur="gaussian_wide", blur_passes=k)).ao
    d = np.abs(a - b)
    # The binomial kernel is a Gaussian only approximately (exact variance, lighter
    # tails); at silhouettes the background exclusion renormalises each pass
    # differently.  Measured: mean ~1e-3, max < 0.05; a wrong sigma gives mean > 5e-3.
    assert d.mean() < 2e-3 and d.max() < 0.08, (d.mean(), d.max())
