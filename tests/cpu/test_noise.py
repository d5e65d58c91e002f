"""Tests for hbao_wgpu.noise (CPU only, fast: ~1 s)."""

from __future__ import annotations

import numpy as np
import pytest

from hbao_wgpu.noise import blue_noise, noise_texture, radial_power_spectrum

SEEDS = (0, 1, 2, 3)


def _low_frequency_fraction(mask: np.ndarray, cutoff: float = 0.5 / 8) -> float:
    """Share of the (mean-removed) spectral energy at radius < cutoff cycles/pixel.

    The default cutoff is 1/8 of the Nyquist radius (0.5 cycles/pixel).
    """
    m = np.asarray(mask, dtype=np.float64)
    power = np.abs(np.fft.fft2(m - m.mean())) ** 2
    fy = np.fft.fftfreq(m.shape[0])[:, None]
    fx = np.fft.fftfreq(m.shape[1])[None, :]
    r = np.hypot(fy, fx)
    return float(power[r < cutoff].sum() / power.sum())


def _points(mask: np.ndarray, level: float):
    ys, xs = np.nonzero(mask < level)
    return ys, xs


def _pair_distances(ys, xs, n):
    """(toroidal distance, whether the shortest path crosses the tile edge) for all pairs."""
    dy = np.abs(ys[:, None] - ys[None, :])
    dx = np.abs(xs[:, None] - xs[None, :])
    tdy = np.minimum(dy, n - dy)
    tdx = np.minimum(dx, n - dx)
    dist = np.hypot(tdy, tdx)
    crosses = (tdy < dy) | (tdx < dx)
    np.fill_diagonal(dist, np.inf)
    return dist, crosses


# --- blue_noise -------------------------------------------------------------


def test_blue_noise_shape_dtype_range():
    b = blue_noise(64, 0)
    assert b.shape == (64, 64)
    assert b.dtype == np.float32
    assert b.min() >= 0.0 and b.max() < 1.0


@pytest.mark.parametrize("size", [4, 8, 16, 32, 64])
def test_blue_noise_ranks_are_uniform(size):
    # Every rank 0 .. N-1 appears exactly once, mapped to (rank + 0.5) / N.
    n = size * size
    b = blue_noise(size, 0)
    expected = ((np.arange(n) + 0.5) / n).astype(np.float32)
    np.testing.assert_array_equal(np.sort(b.ravel()), expected)


def test_blue_noise_deterministic_and_seed_dependent():
    a = blue_noise(64, 7)
    from hbao_wgpu import noise as noise_mod

    noise_mod._blue_noise_cached.cache_clear()
    b = blue_noise(64, 7)  # regenerated from scratch
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(blue_noise(64, 7), blue_noise(64, 8))


def test_blue_noise_cached_and_read_only():
    a = blue_noise(32, 3)
    assert blue_noise(32, 3) is a
    assert not a.flags.writeable
    with pytest.raises(ValueError):
        a[0, 0] = 0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_blue_noise_has_little_low_frequency_energy(seed):
    # Measured at 64x64 (seeds 0-4): blue noise puts 4.7e-7 .. 8.0e-7 of its
    # spectral energy below 1/8 of the Nyquist radius; white noise puts
    # 0.0081 .. 0.0116 there (~48 of 4095 frequencies, as a flat spectrum
    # should).  The measured ratio is ~1e-4, so "blue < 0.01 x white" keeps a
    # 100x margin while still failing for anything with a non-trivial
    # low-frequency floor (a 0.25x bound would be satisfied by far weaker masks).
    blue = _low_frequency_fraction(blue_noise(64, seed))
    white = _low_frequency_fraction(np.random.default_rng(seed).random((64, 64)))
    assert white > 0.005
    assert blue < 0.01 * white, (blue, white)


def test_radial_power_spectrum_blue_vs_white():
    freqs, power = radial_power_spectrum(blue_noise(64, 0))
    assert freqs.shape == power.shape
    assert freqs[0] == 0.0 and power[0] == pytest.approx(0.0, abs=1e-9)  # DC removed
    assert np.all(np.diff(freqs) > 0)
    low = (freqs > 0) & (freqs < 0.5 / 8)
    high = freqs > 0.25
    # Blue: the low band is almost empty relative to the high band (measured ~1e-4).
    assert power[low].mean() < 0.01 * power[high].mean()
    # White: flat spectrum, low and high bands within a factor of 2 of each other.
    wf, wp = radial_power_spectrum(np.random.default_rng(0).random((64, 64)))
    wlow = (wf > 0) & (wf < 0.5 / 8)
    whigh = wf > 0.25
    assert 0.5 < wp[wlow].mean() / wp[whigh].mean() < 2.0


def test_radial_power_spectrum_parseval():
    m = np.random.default_rng(5).random((16, 16))
    freqs, power = radial_power_spectrum(m)
    # Rebuild the per-bin counts to check the average preserves total energy.
    f = np.fft.fftfreq(16)
    idx = np.rint(np.hypot(f[:, None], f[None, :]) * 16).astype(int).ravel()
    counts = np.bincount(idx)
    counts = counts[counts > 0]
    total = np.sum(power * counts)
    assert total == pytest.approx(16 * 16 * np.sum((m - m.mean()) ** 2), rel=1e-9)


@pytest.mark.parametrize("seed", SEEDS)
def test_blue_noise_is_tileable(seed):
    # The 10 % darkest pixels form a well-spread point set on the *torus*:
    # pairs whose shortest path wraps across the tile edge are as far apart as
    # interior pairs (measured minimum: 2.0 for seeds 0-4).  A mask built
    # without wrap-around would put points next to each other across the seam.
    n = 64
    b = blue_noise(n, seed)
    ys, xs = _points(b, 0.1)
    dist, crosses = _pair_distances(ys, xs, n)
    assert crosses[dist < 4].any()  # the seam check is not vacuous
    assert dist[crosses].min() >= np.sqrt(2.0)
    assert dist.min() >= np.sqrt(2.0)
    # White noise at the same density has touching points.
    w = np.random.default_rng(seed).random((n, n))
    wd, _ = _pair_distances(*_points(w, 0.1), n)
    assert wd.min() == 1.0


# --- noise_texture ----------------------------------------------------------


@pytest.mark.parametrize("kind", ["blue", "white", "none"])
def test_noise_texture_layout(kind):
    t = noise_texture(kind, 32, 0)
    assert t.shape == (32, 32, 4)
    assert t.dtype == np.float32
    assert t.flags.writeable
    assert np.all(t[..., 2:] == 0.0)
    assert t[..., 0].min() >= 0.0 and t[..., 0].max() < 1.0
    assert t[..., 1].min() >= 0.0 and t[..., 1].max() <= 1.0


def test_noise_texture_blue_channels():
    t = noise_texture("blue", 64, 0)
    np.testing.assert_array_equal(t[..., 0], blue_noise(64, 0))
    np.testing.assert_array_equal(t[..., 1], blue_noise(64, 1))
    assert not np.array_equal(t[..., 0], t[..., 1])
    # Independent masks: measured corr -0.020 .. 0.002 for seeds 0-5
    # (sampling std for 4096 pixels is ~1/64 = 0.016).
    for seed in SEEDS:
        t = noise_texture("blue", 64, seed)
        corr = np.corrcoef(t[..., 0].ravel(), t[..., 1].ravel())[0, 1]
        assert abs(corr) < 0.1, (seed, corr)
        assert t[..., 1].max() < 1.0


def test_noise_texture_blue_does_not_alias_cache():
    t = noise_texture("blue", 16, 0)
    t[...] = -1.0
    assert blue_noise(16, 0).min() >= 0.0


def test_noise_texture_white():
    t = noise_texture("white", 64, 4)
    np.testing.assert_array_equal(t, noise_texture("white", 64, 4))
    assert not np.array_equal(t, noise_texture("white", 64, 5))
    assert t[..., :2].max() < 1.0 and t[..., :2].min() >= 0.0
    assert abs(np.corrcoef(t[..., 0].ravel(), t[..., 1].ravel())[0, 1]) < 0.1
    assert 0.45 < t[..., :2].mean() < 0.55


def test_noise_texture_none_is_exact():
    t = noise_texture("none", 8)
    assert np.all(t[..., 0] == 0.0)
    assert np.all(t[..., 1] == 1.0)
    assert np.all(t[..., 2:] == 0.0)


@pytest.mark.parametrize("kind", ["Blue", "gaussian", "", None])
def test_noise_texture_bad_kind(kind):
    with pytest.raises(ValueError) as exc:
        noise_texture(kind)
    msg = str(exc.value)
    for allowed in ("'blue'", "'white'", "'none'"):
        assert allowed in msg


@pytest.mark.parametrize("size", [0, 2, 3, 48, 100, 512, -64, 64.0, True])
def test_bad_size(size):
    with pytest.raises(ValueError) as exc:
        noise_texture("none", size)
    assert "power of two between 4 and 256" in str(exc.value)
    with pytest.raises(ValueError):
        blue_noise(size)


@pytest.mark.parametrize("size", [4, 8, 16, 128, 256])
def test_good_sizes_none(size):
    assert noise_texture("none", size).shape == (size, size, 4)
