"""The horizon estimator of HBAO (Bavoil et al. 2008): the HBAO pass with ESTIMATOR = 0
and one layer (gpu/passes/hbao.py HbaoPass, wgsl/hbao_horizon.wgsl march_hbao).
"""

from __future__ import annotations

import numpy as np

from .base import f32, is_ortho
from .march import _steps, dot3, fma, plane_dir, tangent_sines


def march_hbao(ctx, px, dir_px):
    """hbao.wgsl march_hbao: sum of W(r) (sin h_i - sin h_(i-1)) along one direction; with
    SNAP each sample's sine relative to the face plane's along its ray, the horizon
    relative to the tangent's."""
    p, c = ctx.p, ctx.c
    sin_h, sin_t = tangent_sines(p, px, dir_px)
    h = (sin_h - sin_t).astype(f32) if c["SNAP"] else sin_h
    ao = np.zeros(len(px.pos), f32)
    for st in _steps(ctx, px, dir_px):
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            x = (st.dist2 * p["inv_r2"]).astype(f32)  # (r / R)^2
            used = st.use & (st.dist2 > 0) & (x < 1)  # not the centre texel, inside R
            # one layer (two march sectors); SNAP: d.z / |d| - plane_sine over one division
            len_d = np.sqrt(st.dist2)
            e = (st.d[:, 2] / len_d).astype(f32)
            if c["SNAP"]:
                t = plane_dir(px, st.ray, is_ortho(p))
                len_t = np.sqrt(dot3(t))
                e = (fma(st.d[:, 2], len_t, -(t[:, 2] * len_d).astype(f32)) / (len_d * len_t).astype(f32)).astype(f32)
            rise = used & (e > h)
            w = (f32(1) - x) if c["ATTENUATION"] else np.ones_like(x)
            ao = np.where(rise, fma(w, (e - h).astype(f32), ao), ao).astype(f32)
            h = np.where(rise, e, h).astype(f32)
    return ao
