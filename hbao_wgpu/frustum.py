"""The camera's view volume on the CPU: the guard band's widened camera
(`padded_camera`) and the nearest depth of a box inside the volume
(`nearest_visible_depth`), exact in float64."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import checks
from .camera import Camera


def padded_camera(camera: Camera, margin: int) -> Camera:
    """The camera of the image widened by `margin` pixels on every side (Settings.guard_band):
    (width + 2 margin) x (height + 2 margin) pixels whose inner width x height pixels see
    the rays of `camera`'s own pixels (the x and y rows of the projection scale by
    width / (width + 2 margin) and height / (height + 2 margin); near, far and so the
    depth encoding stay).  A perspective camera becomes its intrinsics (focal lengths
    unchanged, principal point moved by the margin); an orthographic one widens its half
    extents.  margin 0 returns `camera` itself, so a render without the band is the
    one it always was (tests/cpu/test_guard_band.py::test_inner_rays_are_the_cameras)."""
    m = checks.integer("guard band margin", margin, 0)
    if m == 0:
        return camera
    w, h = camera.width + 2 * m, camera.height + 2 * m
    try:
        if camera.ortho is not None:
            hw, hh = camera.ortho
            return replace(camera, width=w, height=h, ortho=(hw * w / camera.width, hh * h / camera.height))
        if camera.intrinsics is not None:
            fx, fy, cx, cy = camera.intrinsics
        else:  # glm.perspective's camera: square pixels, centred
            fy = camera.height / (2.0 * math.tan(camera.fov_y / 2.0))
            fx, cx, cy = fy, (camera.width - 1) / 2.0, (camera.height - 1) / 2.0
        return replace(camera, width=w, height=h, intrinsics=(fx, fy, cx + m, cy + m))
    except ValueError as e:
        raise ValueError(f"a guard band of {m} px does not fit this camera ({e}): lower settings.guard_band") from None


_BOX_FACES = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))


def _clip_polygon(poly: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """The part of the convex polygon `poly` (n, 4 homogeneous points) where plane @ v >= 0."""
    d = poly @ plane
    out = []
    for i in range(len(poly)):
        j = (i + 1) % len(poly)
        if d[i] >= 0:
            out.append(poly[i])
        if (d[i] >= 0) != (d[j] >= 0):
            out.append(poly[i] + (poly[j] - poly[i]) * (d[i] / (d[i] - d[j])))
    return np.array(out, np.float64).reshape(-1, 4)


def nearest_visible_depth(bounds, camera: Camera) -> float | None:
    """The smallest view depth -z (>= near) of the box (2, 3) inside the camera's view
    volume, or None when the box lies outside it.  Exact: the box clipped to the volume
    is convex, so its nearest point is a vertex, and each vertex is a corner of a box
    face clipped to the volume or a corner of the volume inside the box
    (tests/cpu/test_guard_band.py::test_nearest_visible_depth_is_exact)."""
    lo, hi = np.asarray(bounds, np.float64)
    corners = np.array(
        [[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    v = camera.view_np()
    view = np.concatenate([corners @ v[:3, :3].T + v[:3, 3], np.ones((8, 1))], 1)
    m, n, f = camera.exact_projection().matrix(), camera.near, camera.far
    planes = [m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], np.array([0, 0, -1.0, -n]), np.array([0, 0, 1.0, f])]
    pts = []
    for face in _BOX_FACES:
        poly = view[list(face)]
        for pl in planes:
            poly = _clip_polygon(poly, pl)
        pts.append(poly[:, 2])
    s, t = np.meshgrid([-1.0, 1.0], [-1.0, 1.0])
    for depth in (n, f):
        o, d = camera.exact_projection().view_rays(s.ravel(), t.ravel())
        p = o + d * depth  # the volume's corners at this depth, view space
        world = (p - v[:3, 3]) @ v[:3, :3]  # the view matrix is a rigid motion
        inside = np.all((world >= lo) & (world <= hi), axis=1)
        pts.append(-np.full(int(inside.sum()), depth))
    z = np.concatenate(pts)
    return float(max(np.min(-z), n)) if len(z) else None
