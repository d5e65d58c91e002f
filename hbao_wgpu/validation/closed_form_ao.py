"""The closed-form AO of the scenes in :mod:`hbao_wgpu.validation.closed_form`, per
family (a sphere on a plane; planes: a wall, a corner, a 2-D profile), and the
hemisphere quadrature that fills the cases with no formula.

AO conventions match :mod:`hbao_wgpu.validation.raytrace` (1 = unoccluded, R = maximum
occluder distance, ``W(t) = 1 - t^2/R^2`` with attenuation, ``W = 1`` within
R without):

* ``'uniform'``: ``AO = 1 - (1/2pi) * integral over the hemisphere of W(t(w)) dw``
  (solid-angle weighting, what HBAO estimates);
* ``'cosine'``: ``AO = 1 - (1/pi) * integral of W(t(w)) cos(theta) dw``.

Formulas used (derivations in the comments beside each function; docs/validation.md
explains them in words):

* unit sphere on a plane, floor point at horizontal distance d from the
  contact, ``D^2 = d^2 + 1``: R = inf: cosine ``1 - 1/D^3``, uniform
  ``sqrt(1 - 1/D^2)``; finite R in closed form for cosine (hard) and for
  uniform with and without attenuation; point on the sphere with normal n
  (R = inf): cosine ``(1 + n_y)/2``, uniform ``1 - acos(n_y)/pi``;
* floor point at distance a from a wall, c = a/R: cosine (hard)
  ``1 - (acos c - c sqrt(1-c^2))/pi``, cosine attenuated
  ``1 - (acos(c)(1 + 2c^2) - 3c sqrt(1-c^2))/pi``, uniform (hard)
  ``(1 + c)/2``, uniform attenuated ``1 - (1 - c)^2/2``;
* the same floor point for ``'cosine_curved'`` (GTAO's estimand with its falloff),
  seen along its normal: a 1-D integral over azimuth of a closed-form horizon;
* two perpendicular walls (a corner), any R: a 1-D integral over azimuth of a
  closed-form integrand (exact up to the quadrature, error < 1e-4);
* extruded 2-D profile with open angles [a1, a2] from the normal (R = inf):
  cosine ``(sin a2 - sin a1)/2``, uniform ``(a2 - a1)/pi`` (groove).

The remaining cases (e.g. a sphere point at finite R) use
:func:`hemisphere_quadrature` tabulated on a 1-D parameter.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache

import numpy as np

from .sampling import (
    check_estimand,
    check_radius,
    hemisphere_directions,
    orthonormal_basis,
    resolve_attenuation,
    to_world,
)

__all__ = [
    "sphere_floor_ao",
    "sphere_surface_ao",
    "wall_ao",
    "wall_curved_ao",
    "two_walls_ao",
    "profile_ao",
    "hemisphere_quadrature",
]

# Quadrature grid of the 1-D tables: error < 1e-4 even where W jumps.
_TABLE_GRID = (192, 384)


# --------------------------------------------------------------------------
# general numerical quadrature


def hemisphere_quadrature(
    normal,
    distance_fn: Callable,
    radius: float,
    estimand: str = "uniform",
    attenuation: bool | None = None,
    n_mu: int = 256,
    n_phi: int = 512,
) -> float:
    """AO at one point by midpoint quadrature over the hemisphere.

    normal: (3,) unit normal at the point.
    distance_fn: maps unit directions (K, 3) to first-hit distances (K,)
    (``inf`` for no hit), with the point as origin.
    radius, estimand, attenuation: as in :func:`hbao_wgpu.validation.raytrace.trace_ao`.
    n_mu x n_phi cells of equal weight (equal solid angle for 'uniform',
    equal projected area for 'cosine'); the error is O(1/n) where W jumps
    (hard radius) and smaller where it is continuous.
    """
    attenuation = resolve_attenuation(estimand, attenuation)
    radius = check_radius(radius)
    n = np.asarray(normal, dtype=np.float64)
    u1 = (np.arange(n_mu) + 0.5) / n_mu
    u2 = (np.arange(n_phi) + 0.5) / n_phi
    u1, u2 = np.meshgrid(u1, u2, indexing="ij")
    x, y, z = hemisphere_directions(u1.ravel(), u2.ravel(), estimand)
    t_, b_ = orthonormal_basis(n)
    dirs = to_world(x, y, z, t_, b_, n)
    t = np.asarray(distance_fn(dirs), dtype=np.float64)
    return 1.0 - float(np.mean(_weight(t, radius, attenuation)))


def _weight(t, radius, attenuation):
    inside = t < radius
    if attenuation and math.isfinite(radius):
        return np.where(inside, 1.0 - (np.minimum(t, radius) / radius) ** 2, 0.0)
    return inside.astype(np.float64)


def _plane_distance(origin, plane_point, plane_normal):
    """distance_fn for an infinite plane."""
    o = np.asarray(origin, float)
    p = np.asarray(plane_point, float)
    m = np.asarray(plane_normal, float)

    def fn(dirs):
        den = dirs @ m
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((p - o) @ m) / den
        return np.where((t > 0) & np.isfinite(t), t, np.inf)

    return fn


def _sphere_distance(origin, centre, r):
    """distance_fn for a sphere (first intersection in front of origin)."""
    oc = np.asarray(origin, float) - np.asarray(centre, float)
    c = oc @ oc - r * r

    def fn(dirs):
        b = dirs @ oc
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            s = np.sqrt(disc)
        t = -b - s
        t = np.where(t > 0, t, -b + s)
        return np.where((disc >= 0) & (t > 0), t, np.inf)

    return fn


def _tabulate(fn, xs):
    return np.array([fn(x) for x in xs])


# --------------------------------------------------------------------------
# sphere resting on a plane


def sphere_floor_ao(d, radius: float = math.inf, estimand: str = "uniform", attenuation: bool | None = None):
    """AO at a floor point a horizontal distance ``d`` from where a unit
    sphere touches the floor (sphere centre at height 1).  Scale d and radius
    by the sphere radius for other sizes.

    d: array (any shape), >= 0.  Returns float64 of d's shape.
    """
    # Geometry: the sphere subtends a cone of half-angle alpha, sin(alpha) =
    # 1/D, whose axis makes angle theta0 with the normal, cos(theta0) = 1/D;
    # its lowest ray grazes the floor (towards the contact point), so the whole
    # cone is in the hemisphere.  Along a ray at angle psi from the axis the
    # first hit is t(psi) = D cos(psi) - sqrt(1 - D^2 sin^2 psi), increasing
    # from D - 1 (axis) to the tangent length d.  With a finite R the hits
    # closer than R form a smaller cone, psi_R, with (law of cosines)
    # cos(psi_R) = (d^2 + R^2) / (2 D R).  Let u0 = cos(effective half-angle).
    #   uniform, hard:       AO = u0                (cap area 2pi(1 - u0))
    #   uniform, attenuated: AO = 1 - [(1 - u0) - I2 / R^2],
    #       I2 = int_{u0}^1 t^2 du = 2D^2(1 - u0^3)/3 - k(1 - u0)
    #            - 2/(3D) (1 - q^3),  k = d^2,  q = sqrt(max(D^2 u0^2 - k, 0))
    #   cosine, hard:        AO = 1 - sin^2(psi) cos(theta0) = 1 - (1 - u0^2)/D
    #       (a cap entirely above the horizon projects to an ellipse of area
    #        pi sin^2(psi) cos(theta0))
    attenuation = resolve_attenuation(estimand, attenuation)
    radius = check_radius(radius)
    d = np.asarray(d, dtype=np.float64)
    k = d * d
    D = np.sqrt(k + 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u0 = d / D
        if math.isfinite(radius):
            R = radius
            u_r = np.clip((k + R * R) / (2.0 * D * R), -1.0, 1.0)
            u0 = np.where(R >= d, u0, u_r)
    if estimand == "cosine":
        if attenuation and math.isfinite(radius):
            return _sphere_floor_quadrature(d, radius, estimand, attenuation)
        return 1.0 - (1.0 - u0 * u0) / D
    if not attenuation or not math.isfinite(radius):
        return u0
    q = np.sqrt(np.maximum(D * D * u0 * u0 - k, 0.0))
    i2 = 2.0 * D * D * (1.0 - u0**3) / 3.0 - k * (1.0 - u0) - 2.0 / (3.0 * D) * (1.0 - q**3)
    return 1.0 - ((1.0 - u0) - i2 / (radius * radius))


@lru_cache(maxsize=16)
def _sphere_floor_table(radius, estimand, attenuation):
    ds = np.concatenate([np.linspace(0.0, 4.0, 81), np.linspace(4.1, 12.0, 80)])
    vals = _tabulate(
        lambda d: hemisphere_quadrature(
            (0, 1, 0),
            _sphere_distance((d, 0.0, 0.0), (0.0, 1.0, 0.0), 1.0),
            radius,
            estimand,
            attenuation,
            *_TABLE_GRID,
        ),
        ds,
    )
    return ds, vals


def _sphere_floor_quadrature(d, radius, estimand, attenuation):
    ds, vals = _sphere_floor_table(radius, estimand, attenuation)
    out = np.interp(d, ds, vals)
    return np.where(d <= ds[-1], out, np.nan)


def sphere_surface_ao(n_y, radius: float = math.inf, estimand: str = "uniform", attenuation: bool | None = None):
    """AO at a point of a unit sphere resting on an infinite plane (y = 0),
    where the outward normal has vertical component ``n_y``.

    Only the plane occludes (the sphere is convex).  R = inf: the plane hides
    the directions below the horizon, a lune of angle acos(n_y) within the
    hemisphere: uniform ``1 - acos(n_y)/pi``, cosine ``(1 + n_y)/2``.  Finite
    R: quadrature tabulated over n_y (error ~1e-4), with the point's height
    ``1 + n_y``.
    """
    attenuation = resolve_attenuation(estimand, attenuation)
    radius = check_radius(radius)
    n_y = np.clip(np.asarray(n_y, dtype=np.float64), -1.0, 1.0)
    if not math.isfinite(radius):
        return (1.0 + n_y) / 2.0 if estimand == "cosine" else 1.0 - np.arccos(n_y) / math.pi
    ys, vals = _sphere_surface_table(radius, estimand, attenuation)
    return np.interp(n_y, ys, vals)


@lru_cache(maxsize=16)
def _sphere_surface_table(radius, estimand, attenuation):
    ys = np.linspace(-1.0, 1.0, 101)

    def one(ny):
        nx = math.sqrt(max(1.0 - ny * ny, 0.0))
        n = np.array([nx, ny, 0.0])
        p = np.array([0.0, 1.0, 0.0]) + n
        return hemisphere_quadrature(
            n, _plane_distance(p, (0, 0, 0), (0, 1, 0)), radius, estimand, attenuation, *_TABLE_GRID
        )

    return ys, _tabulate(one, ys)


# --------------------------------------------------------------------------
# walls


def wall_ao(c, estimand: str = "uniform", attenuation: bool | None = None):
    """AO at a point a distance ``a`` from an infinite plane perpendicular to
    its surface (a floor point next to a wall), ``c = a / R`` (array, >= 0).

    A direction hits the wall within R iff its component towards the wall
    exceeds c.  Cosine: that component is the x of a uniform point on the unit
    disk (Malley), so P = segment area / pi = (acos c - c sqrt(1-c^2))/pi, and
    with attenuation E[W] = (1/pi) int_c^1 2 sqrt(1-x^2)(1 - c^2/x^2) dx
    = (acos(c)(1 + 2c^2) - 3c sqrt(1-c^2))/pi.  Uniform: on the hemisphere the
    component is uniform on [-1, 1] (Archimedes, and the hemisphere is
    symmetric in it), so P = (1 - c)/2 and E[W] = (1/2) int_c^1 (1 - c^2/x^2)
    dx = (1 - c)^2 / 2.
    """
    attenuation = resolve_attenuation(estimand, attenuation)
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    s = np.sqrt(1.0 - c * c)
    if estimand == "cosine":
        occ = (np.arccos(c) * (1.0 + 2.0 * c * c) - 3.0 * c * s) if attenuation else (np.arccos(c) - c * s)
        return 1.0 - occ / math.pi
    return 1.0 - ((1.0 - c) ** 2 / 2.0 if attenuation else (1.0 - c) / 2.0)


def wall_curved_ao(c, n_phi: int = 4096):
    """Estimand ``'cosine_curved'`` (:mod:`hbao_wgpu.validation.raytrace`: what GTAO with
    its falloff estimates) at a floor point a distance ``a`` from a wall, ``c = a / R``
    (array, >= 0), seen along its normal (the unit vector v to the eye is the normal, as
    for an orthographic camera looking straight down).

    With v = n the tangent plane's cosine to v is 0 in every slice, and a direction at
    angle theta to n is occluded iff some point at distance r and elevation e in its slice
    has ``W(r) sin(e) > cos(theta)``.  In the slice at azimuth phi the wall stands at
    horizontal distance ``beta R``, ``beta = c / cos(phi)``; a wall point at elevation e
    lies at ``r = beta R / cos(e)``, so with x = sin(e) the horizon is the maximum of
    ``x (1 - beta^2 / (1 - x^2))``: zero derivative at ``y = 1 - x^2`` with
    ``y^2 + beta^2 y - 2 beta^2 = 0``, ``y = (sqrt(beta^4 + 8 beta^2) - beta^2) / 2``,
    giving ``H = sqrt(1 - y) (1 - beta^2 / y)`` (0 for beta >= 1).  Points nearer than the
    wall's in the same direction have larger W, so hidden wall points never set it.  The
    directions with cos(theta) < H carry cosine weight ``H^2 / 2`` of the slice, so
    ``AO = 1 - (1/2pi) int H(beta(phi))^2 dphi`` over the azimuths facing the wall, done by
    the midpoint rule on n_phi azimuths (error < 1e-5 at 4096).  The hard-radius horizon
    ``H = sqrt(1 - beta^2)`` in the same integral gives :func:`wall_ao`'s cosine form.
    """
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, None)
    phi = ((np.arange(n_phi) + 0.5) / n_phi - 0.5) * math.pi  # the half facing the wall
    beta = c.reshape(-1, 1) / np.cos(phi)
    b2 = beta * beta
    y = (np.sqrt(b2 * b2 + 8.0 * b2) - b2) / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(beta < 1.0, np.sqrt(np.clip(1.0 - y, 0.0, 1.0)) * (1.0 - b2 / y), 0.0)
    h = np.where(beta > 0.0, np.maximum(h, 0.0), 1.0)
    return (1.0 - 0.5 * (h * h).mean(axis=1)).reshape(c.shape)


def two_walls_ao(a, b, radius: float, estimand: str = "uniform", attenuation: bool | None = None, n_phi: int = 4096):
    """AO at a point with two perpendicular occluding planes, both
    perpendicular to its surface, at distances ``a`` and ``b`` (arrays of the
    same shape, >= 0): a floor point in a 90-degree corner, or a wall point.

    Direction with polar angle theta (s = sin theta) and azimuth phi: it meets
    plane i (at azimuth phi_i) at t = a_i / (s cos(phi - phi_i)), so it hits
    within R iff s > g(phi) = min_i (a_i/R) / cos(phi - phi_i) (over
    cos > 0), and then W = 1 - g^2/s^2.  Integrating over theta in closed
    form, with m = sqrt(1 - g^2) for g < 1:
      uniform (cos theta uniform):  hard m,  attenuated m - g^2 atanh(m);
      cosine (disk radius s):       hard (1 - g^2)/2,
                                    attenuated (1 - g^2)/2 + g^2 ln g;
    and E[W] = (1/2pi) int h dphi (uniform) or (1/pi) int h dphi (cosine),
    done by the midpoint rule on n_phi azimuths (error < 1e-4 at 4096).
    """
    attenuation = resolve_attenuation(estimand, attenuation)
    radius = check_radius(radius)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    shape = np.broadcast(a, b).shape
    c1 = np.broadcast_to(a, shape).ravel() / radius
    c2 = np.broadcast_to(b, shape).ravel() / radius
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2.0 * math.pi
    cos1, cos2 = np.cos(phi), np.sin(phi)  # walls at azimuth 0 and pi/2
    towards1, towards2 = cos1 > 0, cos2 > 0
    cos1 = np.where(towards1, cos1, 1.0)
    cos2 = np.where(towards2, cos2, 1.0)
    out = np.empty(c1.shape)
    step = max(1, 2_000_000 // n_phi)
    for i in range(0, len(c1), step):
        g = np.minimum(
            np.where(towards1, c1[i : i + step, None] / cos1, np.inf),
            np.where(towards2, c2[i : i + step, None] / cos2, np.inf),
        )
        inside = g < 1.0
        g = np.where(inside, g, 1.0)
        g2 = g * g
        if estimand == "uniform":
            m = np.sqrt(1.0 - g2)
            h = m - g2 * np.arctanh(np.minimum(m, 1.0 - 2.0**-52)) if attenuation else m
            e = np.where(inside, h, 0.0).mean(axis=1)
        else:
            h = (1.0 - g2) / 2.0
            if attenuation:
                with np.errstate(divide="ignore", invalid="ignore"):
                    h = h + np.where(g > 0, g2 * np.log(g), 0.0)
            e = 2.0 * np.where(inside, h, 0.0).mean(axis=1)
        out[i : i + step] = 1.0 - e
    return out.reshape(shape)


def profile_ao(alpha1, alpha2, estimand: str = "uniform"):
    """AO of an extruded 2-D profile at R = inf: the open directions are those
    whose projection onto the profile plane lies between angles ``alpha1`` <
    ``alpha2`` (radians, from the normal, in [-pi/2, pi/2]).

    The open set is a lune between two planes through the extrusion axis:
    uniform ``(alpha2 - alpha1)/pi`` (lune area 2(alpha2 - alpha1) over 2pi),
    cosine ``(sin alpha2 - sin alpha1)/2`` (its projection onto the disk).
    """
    check_estimand(estimand)
    a1 = np.asarray(alpha1, dtype=np.float64)
    a2 = np.asarray(alpha2, dtype=np.float64)
    if estimand == "cosine":
        return (np.sin(a2) - np.sin(a1)) / 2.0
    return (a2 - a1) / math.pi
