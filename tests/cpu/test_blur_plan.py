"""The blur plan (params.blur_plan): what blur_passes means now that every kind is one
kernel per axis.  No GPU: the kernels and the twin's blur_axis only."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.params import binomial5, binomial_half, blur_plan
from hbao_wgpu.validation import twin


def _full(half: np.ndarray) -> np.ndarray:
    return np.concatenate([half[:0:-1], half])


@pytest.mark.parametrize("k", [1, 2, 3])
def test_binomial_is_k_passes_of_the_5_tap_kernel(k):
    """Uncut (k <= 3), the kernel is the k-fold convolution of [1, 4, 6, 4, 1] / 16:
    the 4k + 1 binomial weights C(4k, 2k + i) / 2^(4k), variance exactly k."""
    want = np.array([1.0])
    for _ in range(k):
        want = np.convolve(want, _full(binomial5()))
    got = _full(binomial_half(k))
    assert len(got) == 4 * k + 1
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    i = np.arange(-2 * k, 2 * k + 1)
    assert np.sum(got * i * i) == pytest.approx(k, abs=1e-12)


@pytest.mark.parametrize("k", [4, 9, 64])
def test_wide_binomials_are_cut_at_three_sigma_and_lose_little(k):
    half = binomial_half(k)
    assert len(half) - 1 == int(np.ceil(3 * np.sqrt(k))) < 2 * k
    assert _full(half).sum() > 0.997  # what the cut drops; the shader renormalises the rest


def test_one_pass_equals_k_passes_inside_a_surface():
    """Away from the image border and background (no renormalisation), one x-then-y
    pass of binomial_half(2) is the old two passes of the 5-tap kernel, to float32
    rounding; at borders and silhouettes it renormalises once instead of twice."""
    rng = np.random.default_rng(1)
    ao = rng.random((24, 30)).astype(np.float32)
    z = np.full(ao.shape, -3.0, np.float32)
    one = ao
    for axis in (0, 1):
        one = twin.blur_axis(one, z, binomial_half(2), axis)
    two = ao
    for _ in range(2):
        for axis in (0, 1):
            two = twin.blur_axis(two, z, binomial5(), axis)
    inner = (slice(4, -4), slice(4, -4))  # beyond the 4-texel half-width from every border
    np.testing.assert_allclose(one[inner], two[inner], rtol=0, atol=2e-7)  # float32 rounding of 2 vs 4 passes
    assert np.abs(one - two).max() > 1e-4  # at the border they differ, so the interior check means something


@pytest.mark.parametrize("blur", ["gaussian", "gaussian_wide", "bilateral"])
def test_every_kind_is_one_dispatch_per_axis(blur):
    plan = blur_plan(hb.Settings(blur=blur, blur_passes=5))
    assert [st.axis for st in plan] == [0, 1]
    assert all(st.bilateral == (blur == "bilateral") for st in plan)
    assert [st.name for st in plan] == [f"{'bilateral_' if blur == 'bilateral' else ''}blur_{a}" for a in "xy"]
    assert blur_plan(hb.Settings(blur=blur, blur_passes=0)) == []
