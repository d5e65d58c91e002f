"""A G-buffer from elsewhere (another renderer), checked and brought to the layout
the passes read: (H, W, 4) float32, view-space normal xyz and encoded depth."""

from __future__ import annotations

import numpy as np

from .camera import Camera, Projection


def as_projection(projection) -> Projection:
    """A `Projection` from a Projection, a Camera or a (4, 4) OpenGL perspective matrix."""
    if isinstance(projection, Projection):
        return projection
    if isinstance(projection, Camera):
        return Projection.from_camera(projection)
    return Projection.from_matrix(projection)


def prepare_gbuffer(normals, depth, projection, depth_encoding: str) -> tuple[np.ndarray, Projection]:
    """The (H, W, 4) float32 G-buffer and the Projection for `render_gbuffer_input`."""
    normals = np.asarray(normals, np.float32)
    depth = np.asarray(depth, np.float32)
    if normals.ndim != 3 or normals.shape[2] != 3:
        raise ValueError(f"normals must be (H, W, 3), got shape {normals.shape}")
    if depth.shape != normals.shape[:2]:
        raise ValueError(f"depth must be (H, W) = {normals.shape[:2]}, got shape {depth.shape}")
    if not (np.all(np.isfinite(normals)) and np.all(np.isfinite(depth))):
        raise ValueError("normals and depth must be finite (mark background with a zero normal)")
    proj = as_projection(projection)
    return np.ascontiguousarray(np.concatenate([normals, depth[..., None]], axis=-1)), proj
