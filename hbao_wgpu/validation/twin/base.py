"""What every twin module shares, as wgsl/common.wgsl and wgsl/depth.wgsl hold it for
the compute passes (gpu/passes/base.py): float32, the projection's kind, the depth
decode, view positions from NDC and view z, the background test, and the settings
resolved for the image size.
"""

from __future__ import annotations

import numpy as np

from ...settings import Settings

f32 = np.float32
HALF_PI = f32(np.pi / 2)


def is_ortho(p) -> bool:
    """The ORTHO override constant of the shaders, from the Params record."""
    return bool(p["ortho"] > 0.5)


def view_z(p, d: np.ndarray, depth_encoding: str) -> np.ndarray:
    """View-space z (negative in front) from the stored depth d (depth.wgsl decode_view_z)."""
    d = d.astype(f32)
    if depth_encoding == "linear":
        return -d
    if is_ortho(p):
        return ((f32(2) * d - f32(1)) - p["p23"]) / p["p22"]
    return -p["p23"] / ((f32(2) * d - f32(1)) + p["p22"])


def view_pos(p, s, t, z) -> np.ndarray:
    """(..., 3) view positions from NDC (s, t) and view z (common.wgsl view_pos)."""
    scale = np.ones_like(z) if is_ortho(p) else -z
    x = (s + p["shift_x"]) * p["inv_p00"] * scale
    return np.stack([x, (t + p["shift_y"]) * p["inv_p11"] * scale, z], axis=-1).astype(f32)


def pixel_to_ndc(p, qx, qy):
    sh = p["texel_shift"]
    return (qx + sh) / p["width"] * f32(2) - f32(1), f32(1) - (qy + sh) / p["height"] * f32(2)


def is_background(g: np.ndarray) -> np.ndarray:
    """G-buffer texels (..., 4) whose normal is the clear value: dot(n, n) < 0.25."""
    return np.sum(g[..., :3] * g[..., :3], axis=-1) < f32(0.25)


def for_image(settings: Settings, gbuffer: np.ndarray) -> Settings:
    """`settings` with resolution 'auto' resolved for the full-resolution G-buffer's
    image size, as the renderer resolves it (Settings.for_size)."""
    return settings.for_size(gbuffer.shape[1], gbuffer.shape[0])
