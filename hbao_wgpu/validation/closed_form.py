"""Scenes whose ambient occlusion is known analytically.

Each scene function returns a :class:`ClosedFormScene` ``(mesh, camera,
analytic)``: a ``trimesh.Trimesh`` in world units, a :class:`Camera` looking
down at the occluder, and an :class:`AnalyticAO` callable that gives the exact
AO at given surface points (NaN where no formula applies).

The formulas, their conventions and derivations are in
:mod:`hbao_wgpu.validation.closed_form_ao` (re-exported here).

The "infinite" planes are 1000 units across and the formulas are applied to
points within 980 units of the origin, so they are exact for R <= 20; at
larger R (and R = inf) rays passing the planes' edges are lost, which changes
AO by < 2e-3 for the points the cameras see.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import trimesh

from ..camera import Camera

# Private, but tests/accuracy/test_reference.py builds its quadratures on them through this module.
from .closed_form_ao import _plane_distance as _plane_distance
from .closed_form_ao import _sphere_distance as _sphere_distance
from .closed_form_ao import (
    hemisphere_quadrature,
    profile_ao,
    sphere_floor_ao,
    sphere_surface_ao,
    two_walls_ao,
    wall_ao,
    wall_curved_ao,
)
from .sampling import check_radius, resolve_attenuation

__all__ = [
    "ClosedFormScene",
    "AnalyticAO",
    "sphere_on_floor",
    "wall",
    "corner",
    "groove",
    "ALL_SCENES",
    "sphere_floor_ao",
    "sphere_surface_ao",
    "wall_ao",
    "wall_curved_ao",
    "two_walls_ao",
    "profile_ao",
    "hemisphere_quadrature",
]

# Half-size of the "infinite" planes: far beyond any radius used and large
# enough that rays escaping past their edges change AO by < ~1e-3 at R = inf.
_BIG = 1000.0
_PLANE_TOL = 1e-3  # |distance to plane| accepted as "on the plane", world units
_NORMAL_TOL = 0.999  # |n . plane normal| accepted as "faces like the plane"


# --------------------------------------------------------------------------
# scene plumbing


class AnalyticAO:
    """Exact AO for the surface points of one scene.

    Call as ``analytic(position, normal, radius=None, estimand='uniform',
    attenuation=None, space='world')``: position and normal (..., 3) (e.g.
    (H, W, 3) from :func:`hbao_wgpu.validation.raytrace.trace_gbuffer`; NaN positions
    allowed), in world space, or view space of the scene's camera with
    ``space='view'``.  radius defaults to ``self.radius``.  Returns float64
    AO of shape (...), NaN where no formula applies (background, points too
    close to an edge of a finite plane, radii the scene has no formula for).

    Attributes: ``name``, ``radius`` (the suggested R), ``radii`` (a note on
    the radii with a formula).
    """

    def __init__(self, name: str, fn: Callable, camera: Camera, radius: float, radii: str):
        self.name = name
        self.radius = radius
        self.radii = radii
        self._fn = fn
        self._camera = camera

    def __call__(
        self,
        position,
        normal,
        radius: float | None = None,
        estimand: str = "uniform",
        attenuation: bool | None = None,
        space: str = "world",
    ):
        attenuation = resolve_attenuation(estimand, attenuation)
        radius = check_radius(self.radius if radius is None else radius)
        p = np.asarray(position, dtype=np.float64)
        n = np.asarray(normal, dtype=np.float64)
        if p.shape != n.shape or p.shape[-1:] != (3,):
            raise ValueError(f"position and normal must both be (..., 3), got {p.shape} and {n.shape}")
        if space == "view":
            view = self._camera.view_np()
            rot = view[:3, :3]
            p = (p - view[:3, 3]) @ rot  # inverse of a rigid transform
            n = n @ rot
        elif space != "world":
            raise ValueError(f"space must be 'world' or 'view', got {space!r}")
        shape = p.shape[:-1]
        p = p.reshape(-1, 3)
        n = n.reshape(-1, 3)
        out = np.full(len(p), np.nan)
        ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(n), axis=1)
        if ok.any():
            out[ok] = self._fn(p[ok], n[ok], radius, estimand, attenuation)
        return out.reshape(shape)

    def __repr__(self):
        return f"AnalyticAO({self.name!r}, radius={self.radius})"


class ClosedFormScene(NamedTuple):
    """(mesh, camera, analytic): see the module docstring."""

    mesh: trimesh.Trimesh
    camera: Camera
    analytic: AnalyticAO


def _quad(corners) -> tuple[np.ndarray, np.ndarray]:
    """Two triangles for a planar quad given by 4 corners in order."""
    v = np.asarray(corners, dtype=np.float64)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _combine(parts) -> trimesh.Trimesh:
    verts, faces, base = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    return trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)


def _on_plane(p, n, axis, value):
    """Points on the plane x_axis = value whose normal is along that axis."""
    return (np.abs(p[:, axis] - value) < _PLANE_TOL) & (np.abs(n[:, axis]) > _NORMAL_TOL)


def _floor(half=_BIG, x0=-_BIG, z0=-_BIG):
    return _quad([[x0, 0, z0], [x0, 0, half], [half, 0, half], [half, 0, z0]])


# --------------------------------------------------------------------------
# scenes


def sphere_on_floor(size: int = 128, subdivisions: int = 5, radius: float = math.inf) -> ClosedFormScene:
    """Unit sphere, centre (0, 1, 0), resting on the floor y = 0 (a square of
    half-size 1000).

    The camera looks down at about 35 degrees from 6 units away; size x size
    pixels.  ``subdivisions``: icosphere level (5: 20480 faces, whose
    centres sit at most 3e-4 inside the true sphere).  ``radius``: the
    suggested R stored on the analytic (any R has a formula on the floor).

    Analytic: floor points by :func:`sphere_floor_ao` (closed forms; cosine
    with attenuation at finite R by tabulated quadrature); sphere points by
    :func:`sphere_surface_ao` on the hit face's normal.
    """
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    sphere.apply_translation((0.0, 1.0, 0.0))
    mesh = _combine([_floor(), (np.asarray(sphere.vertices), np.asarray(sphere.faces))])
    camera = Camera.orbit((0.0, 0.6, 0.0), 6.0, 30.0, 35.0, width=size, height=size)

    def fn(p, n, R, estimand, attenuation):
        out = np.full(len(p), np.nan)
        floor = _on_plane(p, n, 1, 0.0) & (np.abs(p[:, [0, 2]]).max(axis=1) < _BIG - 20.0)
        d = np.hypot(p[floor, 0], p[floor, 2])
        out[floor] = sphere_floor_ao(d, R, estimand, attenuation)
        on_sphere = ~floor & (np.abs(np.linalg.norm(p - (0.0, 1.0, 0.0), axis=1) - 1.0) < 1e-2)
        # The face normal, not the radial direction: the flat face's
        # hemisphere is what the tracer integrates over.
        out[on_sphere] = sphere_surface_ao(n[on_sphere, 1], R, estimand, attenuation)
        return out

    return ClosedFormScene(mesh, camera, AnalyticAO("sphere_on_floor", fn, camera, radius, "any R"))


def wall(size: int = 128, radius: float = 1.0) -> ClosedFormScene:
    """A floor (y = 0, z >= 0) meeting a wall (z = 0, y >= 0) at a right
    angle, both 1000 units across.

    Every point sees exactly one perpendicular plane: floor points at
    distance z from the wall, wall points at height y, so AO =
    :func:`wall_ao` (c = distance / R), for any R (R = inf: 1/2).  The
    camera looks at the base of the wall from 3 units away, 30 degrees
    up.  ``radius``: the suggested R (default 1).
    """
    B = _BIG
    mesh = _combine([_floor(z0=0.0), _quad([[-B, 0, 0], [B, 0, 0], [B, B, 0], [-B, B, 0]])])
    camera = Camera.orbit((0.0, 0.4, 0.6), 3.0, 20.0, 30.0, width=size, height=size)

    def fn(p, n, R, estimand, attenuation):
        out = np.full(len(p), np.nan)
        inner = np.abs(p[:, 0]) < B - 20.0
        floor = _on_plane(p, n, 1, 0.0) & inner & (p[:, 2] >= 0.0)
        wall_pts = ~floor & _on_plane(p, n, 2, 0.0) & inner & (p[:, 1] >= 0.0)
        out[floor] = wall_ao(p[floor, 2] / R, estimand, attenuation)
        out[wall_pts] = wall_ao(p[wall_pts, 1] / R, estimand, attenuation)
        return out

    return ClosedFormScene(mesh, camera, AnalyticAO("wall", fn, camera, radius, "any R"))


def corner(size: int = 128, radius: float = 1.0) -> ClosedFormScene:
    """Floor (y = 0) and two walls (x = 0 and z = 0) meeting at a 90-degree
    corner at the origin, all in the positive octant, 1000 units across.

    Each point sees the two other planes, both perpendicular to it, so AO =
    :func:`two_walls_ao` of its distances to them (floor (x, 0, z): x and z;
    wall x = 0: y and z; wall z = 0: x and y), for any R (R = inf: 1/4).
    The camera looks into the corner from the diagonal, 30 degrees up.
    ``radius``: the suggested R (default 1).
    """
    B = _BIG
    mesh = _combine(
        [
            _floor(x0=0.0, z0=0.0),
            _quad([[0, 0, 0], [0, B, 0], [0, B, B], [0, 0, B]]),
            _quad([[0, 0, 0], [B, 0, 0], [B, B, 0], [0, B, 0]]),
        ]
    )
    camera = Camera.orbit((0.6, 0.4, 0.6), 3.5, 45.0, 30.0, width=size, height=size)

    def fn(p, n, R, estimand, attenuation):
        out = np.full(len(p), np.nan)
        inner = np.all((p > -_PLANE_TOL) & (p < B - 20.0), axis=1)
        taken = np.zeros(len(p), bool)
        for axis, (i, j) in ((1, (0, 2)), (0, (1, 2)), (2, (0, 1))):
            sel = ~taken & inner & _on_plane(p, n, axis, 0.0)
            taken |= sel
            out[sel] = two_walls_ao(np.maximum(p[sel, i], 0.0), np.maximum(p[sel, j], 0.0), R, estimand, attenuation)
        return out

    return ClosedFormScene(mesh, camera, AnalyticAO("corner", fn, camera, radius, "any R"))


def groove(size: int = 128, width: float = 1.0, depth: float = 1.0, length: float = _BIG) -> ClosedFormScene:
    """An infinitely long (2 * ``length``) groove along z, ``width`` wide and
    ``depth`` deep, cut into the ground y = depth; its floor is y = 0.

    Analytic at R = inf only (finite R: NaN), from :func:`profile_ao`: floor
    point at x: open angles +-atan((w/2 -+ x)/depth) (centre: cosine
    (w/2)/sqrt(w^2/4 + depth^2), uniform (2/pi) atan(w/(2 depth))); wall
    point at height y: open from atan((depth - y)/w) above the normal to the
    zenith; ground points: 1.  The camera looks down into the groove along -z
    from 55 degrees up.
    """
    w2, D, L = width / 2.0, float(depth), float(length)
    mesh = _combine(
        [
            _quad([[-w2, 0, -L], [-w2, 0, L], [w2, 0, L], [w2, 0, -L]]),
            _quad([[-w2, 0, -L], [-w2, D, -L], [-w2, D, L], [-w2, 0, L]]),
            _quad([[w2, 0, -L], [w2, 0, L], [w2, D, L], [w2, D, -L]]),
            _quad([[-L, D, -L], [-L, D, L], [-w2, D, L], [-w2, D, -L]]),
            _quad([[w2, D, -L], [w2, D, L], [L, D, L], [L, D, -L]]),
        ]
    )
    camera = Camera.orbit((0.0, 0.4 * D, 0.0), 2.5 * max(width, D), 12.0, 55.0, width=size, height=size)

    def fn(p, n, R, estimand, attenuation):
        out = np.full(len(p), np.nan)
        if math.isfinite(R):
            return out
        inner = np.abs(p[:, 2]) < L - 20.0 * (width + D)
        floor = inner & _on_plane(p, n, 1, 0.0) & (np.abs(p[:, 0]) <= w2)
        x = p[floor, 0]
        out[floor] = profile_ao(-np.arctan((w2 + x) / D), np.arctan((w2 - x) / D), estimand)
        walls = (
            inner
            & ~floor
            & (np.abs(np.abs(p[:, 0]) - w2) < _PLANE_TOL)
            & (np.abs(n[:, 0]) > _NORMAL_TOL)
            & (p[:, 1] >= 0.0)
            & (p[:, 1] <= D)
        )
        e = np.arctan((D - p[walls, 1]) / width)
        out[walls] = profile_ao(e, math.pi / 2.0, estimand)
        ground = inner & ~floor & _on_plane(p, n, 1, D) & (np.abs(p[:, 0]) >= w2)
        out[ground] = 1.0
        return out

    return ClosedFormScene(mesh, camera, AnalyticAO("groove", fn, camera, math.inf, "R = inf only"))


#: name -> scene function, for loops in tests and benchmarks.
ALL_SCENES: dict[str, Callable[..., ClosedFormScene]] = {
    "sphere_on_floor": sphere_on_floor,
    "wall": wall,
    "corner": corner,
    "groove": groove,
}
