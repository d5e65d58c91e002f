"""The twin of the HBAO pass and the layers='auto' probe (gpu/passes/hbao.py HbaoPass,
wgsl/hbao.wgsl main; gpu/passes/layer_probe.py LayerProbePass, wgsl/layer_probe.wgsl):
the direction loop over the estimator the settings choose (horizon.py, gtao.py,
sectors.py), on the march set-up of march.py.  The tile lists (gpu/passes/tiles.py)
only choose which texels run: the twin marches every texel.
"""

from __future__ import annotations

import numpy as np

from ...params import LAYER_PROBE_DELTA, LAYER_PROBE_STRIDE, hbao_constants, probe_overrides, probe_settings
from ...settings import Settings
from .base import HALF_PI, f32, for_image
from .depth import at_ao_resolution, depth_mips, layer2_at_ao_resolution, linearize_depth
from .gtao import gtao_slice
from .horizon import march_hbao
from .march import _Ctx, marching_pixels
from .sectors import march_sectors


def hbao(
    gbuffer: np.ndarray,
    noise: np.ndarray,
    p,
    settings: Settings,
    gbuffer2: np.ndarray | None = None,
    overrides: dict | None = None,
) -> np.ndarray:
    """Raw AO at the AO resolution, float32 in [0, 1], from the full G-buffer (H, W, 4),
    the noise texture (N, N, 4) and the Params record of the AO resolution
    (params.gpu_constants with the resolution factor), as wgsl/hbao.wgsl computes it.
    Settings.layers = 2 takes the GPU's layer-2 G-buffer `gbuffer2` too, the peel's or a
    given one (layer2_at_ao_resolution; the twin does not rasterise: check it with
    peel_violations).  `overrides` replace shader constants (the probe's
    params.probe_overrides)."""
    if settings.layers == "auto":
        raise ValueError("the twin marches a resolved layer count: settings.replace(layers=AOResult.layers)")
    settings = for_image(settings, gbuffer)
    if (settings.layers == 2) != (gbuffer2 is not None):
        raise ValueError(f"settings.layers={settings.layers} needs gbuffer2 exactly when layers is 2")
    gbuffer_full, gbuffer = gbuffer, at_ao_resolution(gbuffer, settings)
    c = {**hbao_constants(settings, noise.shape[0]), **(overrides or {})}
    zbuf = linearize_depth(gbuffer, p, settings.depth_encoding)
    px = marching_pixels(gbuffer, zbuf, noise, p, c)
    g2 = None if gbuffer2 is None else layer2_at_ao_resolution(gbuffer2, gbuffer_full, settings)
    zbuf2 = None if g2 is None else linearize_depth(g2, p, settings.depth_encoding, layer=2)
    ctx = _Ctx(zbuf, p, c, zbuf2, depth_mips(zbuf) if c.get("DEPTH_MIPS") else None)
    dirs = c["DIRECTIONS"]
    groups = f32(dirs // 4)
    total = np.zeros(len(px.iy), f32)
    wsum = np.zeros(len(px.iy), f32)
    # slice 2m at (m + rot) * 90deg / groups, slice 2m + 1 a quarter turn on; one
    # rotation per group (hbao.wgsl main)
    tc, ts = np.cos(HALF_PI / groups).astype(f32), np.sin(HALF_PI / groups).astype(f32)
    a0 = (HALF_PI * px.rot / groups).astype(f32)
    dx, dy = np.cos(a0).astype(f32), np.sin(a0).astype(f32)
    for k in range(dirs // 2):
        dir_px = np.stack([dx, dy] if k % 2 == 0 else [-dy, dx], axis=-1).astype(f32)
        if k % 2 == 1:
            dx, dy = (dx * tc - dy * ts).astype(f32), (dx * ts + dy * tc).astype(f32)
        if c["ESTIMATOR"] == 0:
            march = march_sectors if zbuf2 is not None else march_hbao
            total += march(ctx, px, dir_px)
            total += march(ctx, px, -dir_px)
        else:
            arc, jac = gtao_slice(ctx, px, dir_px)
            total += arc
            wsum += jac
    if c["ESTIMATOR"] == 0:
        ao = f32(1) - p["strength"] * total / (f32(dirs) * (f32(1) - p["sin_bias"]))
    else:
        ao = f32(1) - p["strength"] * (f32(1) - total / wsum)
    out = np.ones(gbuffer.shape[:2], f32)
    out[px.iy, px.ix] = np.clip(ao, 0, 1)
    return out


# ----------------------------------------------------------------- layer_probe.wgsl
def layer_share(gbuffer: np.ndarray, gbuffer2: np.ndarray, noise: np.ndarray, p, settings: Settings) -> float:
    """Settings.layers = 'auto': the share of surface AO texels that the probe march
    (params.probe_settings) with two layers makes darker than with one by more than
    params.LAYER_PROBE_DELTA (LayerProbePass, wgsl/layer_probe.wgsl), over every
    params.LAYER_PROBE_STRIDE-th AO texel along each axis (the probe march has no noise,
    so those texels' AO is that of a march over every texel)."""
    probe, over = probe_settings(settings), probe_overrides(settings)
    one = hbao(gbuffer, noise, p, probe, np.zeros_like(gbuffer2), over)  # LAYER2_EMPTY: sectors, no layer 2
    two = hbao(gbuffer, noise, p, probe, gbuffer2, over)
    surface = linearize_depth(at_ao_resolution(gbuffer, settings), p, settings.depth_encoding) != 0
    k = LAYER_PROBE_STRIDE
    surface, changed = surface[::k, ::k], (one - two)[::k, ::k] > f32(LAYER_PROBE_DELTA)
    return float(np.mean(changed[surface])) if surface.any() else 0.0
