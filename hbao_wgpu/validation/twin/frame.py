"""The twin's passes in the renderer's order (gpu/renderer.py Renderer.render): the
march, the blur and the upsample, with and without a guard band.
"""

from __future__ import annotations

import numpy as np

from ...params import crop_guard, guard_texels, resolution_factor, shift_noise
from ...settings import Settings
from .base import for_image
from .blur_pass import blur, upsample
from .hbao_pass import hbao


def run(gbuffer: np.ndarray, noise: np.ndarray, p, settings: Settings, gbuffer2=None) -> tuple[np.ndarray, np.ndarray]:
    """(raw AO at the AO resolution, final full-resolution AO) from a G-buffer (and the
    layer-2 one with Settings.layers = 2), as the GPU passes compute them."""
    settings = for_image(settings, gbuffer)
    raw = hbao(gbuffer, noise, p, settings, gbuffer2)
    out = blur(raw, gbuffer, p, settings)
    if resolution_factor(settings) > 1:
        out = upsample(out, gbuffer, p, settings)
    return raw, out


def run_guarded(
    gbuffer: np.ndarray, noise: np.ndarray, p, settings: Settings, guard: int, gbuffer2=None
) -> tuple[np.ndarray, np.ndarray]:
    """`run` under a guard band (Settings.guard_band), as Renderer.render does it: on the
    G-buffer(s) padded by `guard` pixels per side (AOResult.padded, AOResult.guard_px)
    with `p` of the padded frame (params.gpu_constants of camera.padded_camera's
    projection and size), the noise rolled so the image keeps its own, then cropped
    back to the image: (raw AO at the AO resolution, final AO), both of the image only."""
    raw, out = run(gbuffer, shift_noise(noise, guard_texels(guard, settings)), p, settings, gbuffer2)
    return crop_guard(raw, guard_texels(guard, settings)), crop_guard(out, guard)
