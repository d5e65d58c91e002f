"""Per-pixel noise for HBAO: blue-noise masks (void-and-cluster) and noise textures.

The HBAO pass rotates its sampling directions and jitters the first step along
each direction per pixel; the noise texture supplies both, tiled over the
screen.  Channel layout of :func:`noise_texture` (float32, shape (size, size, 4)):

* channel 0: rotation fraction in [0, 1) (the shader multiplies by 2*pi / dirs)
* channel 1: jitter fraction in [0, 1) of the first step ('none' gives 1.0,
  i.e. a full first step and no jitter)
* channels 2, 3: zero

Blue noise is generated with Ulichney's void-and-cluster algorithm (1993) on a
torus, so the mask tiles seamlessly and has almost no low-frequency energy.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["NOISE_KINDS", "blue_noise", "noise_texture", "radial_power_spectrum"]

NOISE_KINDS = ("blue", "white", "none")
MIN_SIZE = 4
MAX_SIZE = 256

# Void-and-cluster parameters (Ulichney 1993).
_SIGMA = 1.5
_INITIAL_FRACTION = 0.1


def _check_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ValueError(f"noise size must be an integer power of two between {MIN_SIZE} and {MAX_SIZE}, got {size!r}")
    n = int(size)
    if n < MIN_SIZE or n > MAX_SIZE or (n & (n - 1)) != 0:
        raise ValueError(
            f"noise size must be a power of two between {MIN_SIZE} and {MAX_SIZE} "
            f"(4, 8, 16, 32, 64, 128, 256), got {size!r}"
        )
    return n


def _toroidal_kernel(n: int, sigma: float) -> np.ndarray:
    """Gaussian exp(-r^2 / (2 sigma^2)) on an n x n torus, centred at (0, 0)."""
    d = np.arange(n)
    d = np.minimum(d, n - d).astype(np.float64)
    r2 = d[:, None] ** 2 + d[None, :] ** 2
    return np.exp(-r2 / (2.0 * sigma * sigma))


class _Energy:
    """Energy field (pattern circularly convolved with the kernel), kept incrementally.

    ``tiled`` is the kernel repeated 2 x 2, so the kernel shifted to (y, x) is the
    view ``tiled[n - y:2n - y, n - x:2n - x]`` (no copy, no np.roll).
    """

    def __init__(self, pattern: np.ndarray, kernel: np.ndarray):
        self.n = pattern.shape[0]
        self.tiled = np.tile(kernel, (2, 2))
        # Circular convolution via FFT for the starting field (kernel is symmetric).
        self.field = np.real(np.fft.ifft2(np.fft.fft2(pattern.astype(np.float64)) * np.fft.fft2(kernel)))

    def shifted(self, y: int, x: int) -> np.ndarray:
        n = self.n
        return self.tiled[n - y : 2 * n - y, n - x : 2 * n - x]

    def add(self, y: int, x: int) -> None:
        self.field += self.shifted(y, x)

    def remove(self, y: int, x: int) -> None:
        self.field -= self.shifted(y, x)


def _tightest_cluster(field: np.ndarray, pattern: np.ndarray) -> int:
    """Flat index of the 1 with the highest energy (first on ties)."""
    return int(np.where(pattern, field, -np.inf).argmax())


def _largest_void(field: np.ndarray, pattern: np.ndarray) -> int:
    """Flat index of the 0 with the lowest energy (first on ties)."""
    return int(np.where(pattern, np.inf, field).argmin())


def _void_and_cluster(n: int, seed: int) -> np.ndarray:
    """Ranks 0 .. n*n-1 as an (n, n) int array."""
    total = n * n
    kernel = _toroidal_kernel(n, _SIGMA)
    rng = np.random.default_rng(seed)

    # Initial binary pattern: ~10 % ones, at random.
    ones = max(1, int(round(_INITIAL_FRACTION * total)))
    flat = np.zeros(total, dtype=bool)
    flat[rng.choice(total, size=ones, replace=False)] = True
    pattern = flat.reshape(n, n)

    # Relax: move the tightest cluster into the largest void until they coincide.
    energy = _Energy(pattern, kernel)
    flat_pattern = pattern.reshape(-1)
    for _ in range(50 * total):  # guard; converges long before in practice
        c = _tightest_cluster(energy.field, pattern)
        flat_pattern[c] = False
        energy.remove(*divmod(c, n))
        v = _largest_void(energy.field, pattern)
        flat_pattern[v] = True
        energy.add(*divmod(v, n))
        if v == c:
            break
    prototype = pattern.copy()
    prototype_field = energy.field.copy()

    ranks = np.empty(total, dtype=np.int64)

    # Phase 1: remove the tightest clusters of the prototype, ranks ones-1 .. 0.
    flat_pattern = pattern.reshape(-1)
    for rank in range(ones - 1, -1, -1):
        c = _tightest_cluster(energy.field, pattern)
        flat_pattern[c] = False
        energy.remove(*divmod(c, n))
        ranks[c] = rank

    # Phase 2 (ones .. total/2 - 1) and phase 3 (total/2 .. total - 1).
    # Phase 3 swaps the roles of 0s and 1s and inserts a 1 at the tightest
    # cluster of 0s.  With a linear filter the energy of the 0s is
    # sum(kernel) - energy of the 1s, so the tightest cluster of 0s is exactly
    # the 0 with the lowest energy of 1s: the same selection as phase 2.
    pattern = prototype
    flat_pattern = pattern.reshape(-1)
    energy.field = prototype_field
    for rank in range(ones, total):
        v = _largest_void(energy.field, pattern)
        flat_pattern[v] = True
        energy.add(*divmod(v, n))
        ranks[v] = rank

    return ranks.reshape(n, n)


@functools.lru_cache(maxsize=32)
def _blue_noise_cached(size: int, seed: int) -> np.ndarray:
    ranks = _void_and_cluster(size, seed)
    out = ((ranks.astype(np.float64) + 0.5) / float(size * size)).astype(np.float32)
    out.setflags(write=False)
    return out


def blue_noise(size: int = 64, seed: int = 0) -> np.ndarray:
    """Tileable blue-noise threshold mask, shape (size, size), float32 in [0, 1).

    Void-and-cluster (Ulichney 1993) on a torus with a Gaussian energy filter,
    sigma = 1.5.  Every rank 0 .. size^2-1 appears once and is mapped to
    ``(rank + 0.5) / size^2``, so the values are exactly uniform.  Deterministic
    for a given ``seed``; results are cached and the returned array is
    read-only (copy it to modify).
    """
    n = _check_size(size)
    return _blue_noise_cached(n, int(seed))


def noise_texture(kind: str, size: int = 64, seed: int = 0) -> np.ndarray:
    """Noise texture, shape (size, size, 4) float32 (new, writeable array).

    Channel 0 = rotation fraction in [0, 1), channel 1 = jitter fraction in
    [0, 1), channels 2 and 3 = 0.

    * ``'blue'``: two independent blue-noise masks (seeds ``seed`` and ``seed + 1``)
    * ``'white'``: ``np.random.default_rng(seed).random`` (float32, in [0, 1))
    * ``'none'``: rotation 0 and jitter exactly 1.0 (no rotation, full first step)
    """
    if kind not in NOISE_KINDS:
        raise ValueError(f"unknown noise kind {kind!r}; allowed values are " + ", ".join(repr(k) for k in NOISE_KINDS))
    n = _check_size(size)
    tex = np.zeros((n, n, 4), dtype=np.float32)
    if kind == "blue":
        tex[..., 0] = blue_noise(n, seed)
        tex[..., 1] = blue_noise(n, seed + 1)
    elif kind == "white":
        rng = np.random.default_rng(seed)
        # dtype=float32 draws directly in [0, 1); casting float64 draws could round to 1.0.
        tex[..., :2] = rng.random((n, n, 2), dtype=np.float32)
    else:  # 'none'
        tex[..., 1] = 1.0
    return tex


def radial_power_spectrum(mask) -> tuple[np.ndarray, np.ndarray]:
    """Radially averaged power spectrum of a 2-D mask.

    The mean is removed, ``|FFT2|^2`` is taken and averaged over annuli of width
    1/N cycles per pixel (N = the larger side).  Returns ``(freqs, power)``:
    ``freqs`` are the annulus centres in cycles per pixel (Nyquist = 0.5; the
    corners reach ~0.707), ``power`` the mean power in each annulus (NaN-free:
    only non-empty annuli are returned).  Bin 0 holds DC, which is zero after
    mean removal.
    """
    m = np.asarray(mask, dtype=np.float64)
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {m.shape}")
    h, w = m.shape
    spec = np.abs(np.fft.fft2(m - m.mean())) ** 2
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    r = np.sqrt(fy * fy + fx * fx)
    n = max(h, w)
    idx = np.rint(r * n).astype(np.int64).ravel()
    counts = np.bincount(idx)
    sums = np.bincount(idx, weights=spec.ravel())
    keep = counts > 0
    freqs = np.arange(counts.size, dtype=np.float64)[keep] / n
    power = sums[keep] / counts[keep]
    return freqs, power
