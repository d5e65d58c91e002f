"""The twin's side of the G-buffer passes (gpu/passes/gbuffer.py, gpu/passes/peel.py):
it does not rasterise (it reads the G-buffers the GPU made), so what it has is the
check of the peel's invariant (PeelPass, wgsl/gbuffer_peel.wgsl).
"""

from __future__ import annotations

import numpy as np

from .base import f32


def peel_violations(z1: np.ndarray, z2: np.ndarray, separation: float, tol: float = 0.0) -> np.ndarray:
    """The texels (bool (H, W)) that break the peel's invariant (wgsl/gbuffer_peel.wgsl):
    every layer-2 texel is background (0) or at least `separation` behind layer 1 at
    that pixel (z2 <= z1 - separation, view z negative), and layer 2 is empty where
    layer 1 is.  Below full resolution the peel's texels are the AO resolution's: give
    layer 1 there (at_ao_resolution), the texels it compared with.  `tol`: view units
    allowed for the depth decode of both layers (the shader compares the exact fragment
    z with layer 1's decoded z)."""
    has2 = z2 != 0
    return (has2 & (z1 == 0)) | (has2 & (z1 != 0) & (z2 > z1 - f32(separation) + f32(tol)))
