"""Hemisphere sampling shared by the ray tracer, the closed-form quadrature and the
accuracy tests: the two estimands (and the checks of the arguments that name them),
their maps from the unit square to the hemisphere, the Hammersley point set, a
tangent frame about a normal, and the offset of ray origins off the surface.
docs/validation.md explains the estimands and why the offset is relative.

Every function works in the dtype it is given (float32 in, float32 out), so the ray
tracer's float32 batches and the float64 quadrature share one formula.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..checks import boolean, choice

__all__ = [
    "ESTIMANDS",
    "OFFSET_REL",
    "check_estimand",
    "check_radius",
    "resolve_attenuation",
    "radical_inverse_base2",
    "hammersley",
    "polar_map",
    "hemisphere_directions",
    "orthonormal_basis",
    "to_world",
    "offset_origins",
]

#: The two AO estimands: solid-angle ('uniform', HBAO's) and cosine-weighted ('cosine').
ESTIMANDS = ("uniform", "cosine")

#: Default ray-origin offset, relative to the coordinate scale of each point.
OFFSET_REL = 1e-4


def check_estimand(estimand) -> str:
    """`estimand` if it is one of :data:`ESTIMANDS` (TypeError for a non-string, ValueError otherwise)."""
    return choice("estimand", estimand, ESTIMANDS)


def check_radius(radius) -> float:
    """The AO radius R as a float: a real number > 0, ``inf`` allowed (every hit counts)."""
    if isinstance(radius, (bool, np.bool_)) or not isinstance(radius, numbers.Real):
        raise TypeError(f"radius must be a number > 0 (inf allowed), got {radius!r} ({type(radius).__name__})")
    radius = float(radius)
    if not radius > 0.0:  # NaN fails too
        raise ValueError(f"radius must be > 0 (inf allowed), got {radius!r}")
    return radius


def resolve_attenuation(estimand, attenuation) -> bool:
    """Whether hits are weighted by W(t) = 1 - t^2/R^2: `attenuation`, or by default True
    for 'uniform' (HBAO's falloff) and False for 'cosine' (a hard radius)."""
    check_estimand(estimand)
    return estimand == "uniform" if attenuation is None else boolean("attenuation", attenuation)


def radical_inverse_base2(k) -> np.ndarray:
    """Van der Corput radical inverse of non-negative integers k (< 2^32), float64 in [0, 1)."""
    v = np.asarray(k, dtype=np.uint64) & np.uint64(0xFFFFFFFF)
    v = ((v >> np.uint64(1)) & np.uint64(0x55555555)) | ((v & np.uint64(0x55555555)) << np.uint64(1))
    v = ((v >> np.uint64(2)) & np.uint64(0x33333333)) | ((v & np.uint64(0x33333333)) << np.uint64(2))
    v = ((v >> np.uint64(4)) & np.uint64(0x0F0F0F0F)) | ((v & np.uint64(0x0F0F0F0F)) << np.uint64(4))
    v = ((v >> np.uint64(8)) & np.uint64(0x00FF00FF)) | ((v & np.uint64(0x00FF00FF)) << np.uint64(8))
    v = ((v >> np.uint64(16)) & np.uint64(0x0000FFFF)) | ((v & np.uint64(0x0000FFFF)) << np.uint64(16))
    return v.astype(np.float64) * (1.0 / 4294967296.0)


def hammersley(k0: int, k1: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points k0..k1-1 of the n-point Hammersley set: ((k + 0.5) / n, radical inverse of k), float64."""
    k = np.arange(k0, k1)
    return (k + 0.5) / n, radical_inverse_base2(k)


def polar_map(u1, estimand: str) -> tuple[np.ndarray, np.ndarray]:
    """(r, z): distance from the normal axis and height along the normal of the direction
    that the square's first coordinate u1 in [0, 1) maps to.

    ``'uniform'``: uniform in solid angle, z = cos(theta) = u1.  ``'cosine'``: Malley's
    method, a uniform point of the unit disk lifted to the hemisphere, r = sqrt(u1).
    """
    check_estimand(estimand)
    if estimand == "uniform":
        return np.sqrt(np.maximum(1.0 - u1 * u1, 0.0)), u1
    return np.sqrt(u1), np.sqrt(np.maximum(1.0 - u1, 0.0))


def hemisphere_directions(u1, u2, estimand: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map points of the unit square to local hemisphere directions.

    u1, u2: arrays of the same shape, values in [0, 1); u1 sets the polar angle
    (:func:`polar_map`), u2 the azimuth 2 pi u2.  Returns (x, y, z), unit length,
    z along the normal (z >= 0).
    """
    check_estimand(estimand)
    u1 = np.asarray(u1)
    phi = (2.0 * math.pi) * np.asarray(u2)
    r, z = polar_map(u1, estimand)
    return r * np.cos(phi), r * np.sin(phi), z


def orthonormal_basis(n) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t, b) with (t, b, n) right-handed and orthonormal.

    n: (..., 3) unit vectors.  Returns two (..., 3) arrays of n's dtype.
    Branch-free construction of Duff et al., "Building an Orthonormal Basis,
    Revisited" (JCGT 2017).
    """
    n = np.asarray(n)
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    sign = np.where(nz >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + nz)
    b = nx * ny * a
    t = np.stack([1.0 + sign * nx * nx * a, sign * b, -sign * nx], axis=-1)
    bt = np.stack([b, sign + ny * ny * a, -ny], axis=-1)
    return t.astype(n.dtype, copy=False), bt.astype(n.dtype, copy=False)


def to_world(x, y, z, t, b, n) -> np.ndarray:
    """Local directions (x, y, z) in the frame (t, b, n): ``x t + y b + z n``, shape (..., 3).

    t, b, n: (..., 3), broadcast against x, y, z with a trailing axis (give them a
    length-1 axis where x has a per-sample axis, e.g. ``t[:, None]``)."""
    t, b, n = np.asarray(t), np.asarray(b), np.asarray(n)
    return np.stack([x * t[..., k] + y * b[..., k] + z * n[..., k] for k in range(3)], axis=-1)


def offset_origins(p, n, eye, offset: float | None = None, offset_rel: float = OFFSET_REL) -> np.ndarray:
    """Ray origins moved off the surface along the normal: ``p + eps n``, (M, 3) float64.

    p, n: (M, 3) surface points and unit normals; eye: (3,) the camera position.
    eps is ``offset`` (world units) when given, else ``offset_rel * max(|p|_inf,
    |p - eye|)`` per point: float32 rounding of the ray's origin and of the hit
    scales with those magnitudes, not with the scene's size.
    """
    p = np.asarray(p, dtype=np.float64)
    if offset is None:
        eps = offset_rel * np.maximum(np.abs(p).max(axis=1), np.linalg.norm(p - np.asarray(eye, np.float64), axis=1))
    else:
        eps = np.full(len(p), float(offset))
    return p + eps[:, None] * n
