"""The twin of the passes between the G-buffer and the march: depth linearisation
(gpu/passes/linearize.py LinearizeDepthPass, wgsl/linearize_depth.wgsl), normals from
depth (gpu/passes/normals.py NormalsPass, wgsl/normals.wgsl), the texels the AO is
marched on (gpu/passes/downsample.py DownsamplePass, wgsl/downsample.wgsl) and the
view-z MIP chain (gpu/passes/depth_mips.py DepthMipsPass, wgsl/depth_mips.wgsl, read
by wgsl/depth_mips_read.wgsl).  The layer pair (gpu/passes/layer_pair.py
LayerPairPass) only packs both layers' view z into one texture: its twin is the two
linearised layers side by side.
"""

from __future__ import annotations

import numpy as np

from ...params import DEPTH_MIP_LEVELS, DEPTH_MIP_OFFSET, resolution_factor
from ...settings import Settings
from .base import f32, for_image, is_background, is_ortho, pixel_to_ndc, view_pos, view_z


# ----------------------------------------------------------------- linearize_depth.wgsl
def linearize_depth(gbuffer: np.ndarray, p, depth_encoding: str, layer: int = 1) -> np.ndarray:
    """(H, W) float32 view z of every texel, 0 on background (valid z is <= -near < 0).
    `layer` 2: where the peeled normal faces away from the camera (a back face,
    wgsl/gbuffer_peel.wgsl, which writes that view z itself) the texel holds -z > 0."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        z = view_z(p, gbuffer[..., 3], depth_encoding)
    if layer == 2:
        h, w = gbuffer.shape[:2]
        qx, qy = np.meshgrid(np.arange(w, dtype=f32) + f32(0.5), np.arange(h, dtype=f32) + f32(0.5))
        s, t = pixel_to_ndc(p, qx, qy)
        ray = view_pos(p, s, t, np.full((h, w), f32(-1)))
        if is_ortho(p):
            ray = np.broadcast_to(np.array([0, 0, -1], f32), ray.shape)
        z = np.where(np.sum(gbuffer[..., :3] * ray, -1, dtype=f32) > 0, -z, z)
    return np.where(is_background(gbuffer), f32(0), z).astype(f32)


def reconstruct(gbuffer: np.ndarray, p, depth_encoding: str) -> np.ndarray:
    """(H, W, 3) float32 view positions of every texel centre (NaN on background)."""
    h, w = gbuffer.shape[:2]
    qx, qy = np.meshgrid(np.arange(w, dtype=f32) + f32(0.5), np.arange(h, dtype=f32) + f32(0.5))
    s, t = pixel_to_ndc(p, qx, qy)
    pos = view_pos(p, s, t, view_z(p, gbuffer[..., 3], depth_encoding))
    pos[is_background(gbuffer)] = np.nan
    return pos


# ----------------------------------------------------------------- normals.wgsl
def _shifted(a: np.ndarray, dy: int, dx: int, fill) -> np.ndarray:
    """a[i + dy, j + dx] for every (i, j) (|dy|, |dx| <= 1), `fill` outside the image."""
    h, w = a.shape[:2]
    pad = ((1, 1), (1, 1)) + ((0, 0),) * (a.ndim - 2)
    return np.pad(a, pad, constant_values=fill)[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]


def _axis_diff(pos, zbuf, dy, dx):
    """normals.wgsl axis_diff over the whole image: (difference vectors, has one)."""
    za, zb = _shifted(zbuf, dy, dx, f32(0)), _shifted(zbuf, -dy, -dx, f32(0))
    pa, pb = _shifted(pos, dy, dx, f32(0)), _shifted(pos, -dy, -dx, f32(0))
    has_a, has_b = za != 0, zb != 0
    ahead = has_a & (~has_b | (np.abs(za - zbuf) <= np.abs(zb - zbuf)))
    d = np.where(ahead[..., None], pa - pos, np.where(has_b[..., None], pos - pb, f32(0)))
    return d.astype(f32), has_a | has_b


def derive_normals(zbuf: np.ndarray, p) -> np.ndarray:
    """(H, W, 3) float32 view normals from the full-resolution view z alone (zeros on
    background), as wgsl/normals.wgsl makes them: on each axis the difference to the
    neighbour nearer in z, the cross product of the two, facing the camera."""
    h, w = zbuf.shape
    qx, qy = np.meshgrid(np.arange(w, dtype=f32) + f32(0.5), np.arange(h, dtype=f32) + f32(0.5))
    s, t = pixel_to_ndc(p, qx, qy)
    pos = view_pos(p, s, t, zbuf)
    ray = np.broadcast_to(np.array([0, 0, -1], f32), pos.shape) if is_ortho(p) else pos
    dx, okx = _axis_diff(pos, zbuf, 0, 1)
    dy, oky = _axis_diff(pos, zbuf, 1, 0)
    m = np.cross(dy, dx).astype(f32)
    len2 = np.sum(m * m, -1, dtype=f32)
    with np.errstate(divide="ignore", invalid="ignore"):
        facing = (-ray / np.sqrt(np.sum(ray * ray, -1, dtype=f32))[..., None]).astype(f32)
        ok = np.asarray(okx & oky & (len2 > 0))
        n = np.where(ok[..., None], m / np.sqrt(len2)[..., None], facing).astype(f32)
    away = np.asarray(np.sum(n * ray, -1, dtype=f32) > 0)
    n = np.where(away[..., None], -n, n)
    return np.where((zbuf != 0)[..., None], n, f32(0)).astype(f32)


# ----------------------------------------------------------------- downsample.wgsl
def at_ao_resolution(gbuffer: np.ndarray, settings: Settings) -> np.ndarray:
    """The G-buffer texels the AO is marched on (downsample.wgsl, and hbao.wgsl's
    normal read): texel f*i of every f x f block, f the resolution factor."""
    f = resolution_factor(for_image(settings, gbuffer))
    return gbuffer if f == 1 else gbuffer[::f, ::f]


def layer2_at_ao_resolution(gbuffer2: np.ndarray, gbuffer: np.ndarray, settings: Settings) -> np.ndarray:
    """Layer 2's G-buffer texels the AO is marched on: the peel's own (AOResult.gbuffer2 of
    a mesh render, rasterised at the AO resolution: PeelPass) as they are; a full-resolution
    one (a layer 2 given to ao_from_gbuffer) through the same texel of each block as
    layer 1 (downsample.wgsl, DownsamplePass).  Told apart by size: the two coincide only
    where the AO resolution is the full one (f = 1, or a 1 x 1 image)."""
    low = at_ao_resolution(gbuffer, settings)
    return gbuffer2 if gbuffer2.shape[:2] == low.shape[:2] else at_ao_resolution(gbuffer2, settings)


# ----------------------------------------------------------------- depth_mips.wgsl
def depth_mips(zbuf: np.ndarray) -> list[np.ndarray]:
    """The view-z MIP chain (wgsl/depth_mips.wgsl, resources.DepthMips): level 0 the
    AO-resolution view z padded with zeros to a multiple of 2^DEPTH_MIP_LEVELS, level l
    texel i = level l - 1 texel 2i (so = level 0 texel i * 2^l)."""
    n = 2**DEPTH_MIP_LEVELS
    h, w = zbuf.shape
    level = np.zeros((-(-h // n) * n, -(-w // n) * n), f32)
    level[:h, :w] = zbuf
    out = [level]
    for _ in range(DEPTH_MIP_LEVELS):
        out.append(np.ascontiguousarray(out[-1][::2, ::2]))
    return out


def sample_texel(offx, offy, tx, ty, h: int, w: int):
    """wgsl/depth_mips_read.wgsl sample_texel: (row, column) of the level-0 texel the
    sample's depth stands for, and its level, from the sample's offset (offx, offy) to
    the pixel centre: l = floor(log2(max |offset|)) - DEPTH_MIP_OFFSET clamped to
    [0, DEPTH_MIP_LEVELS] (the exponent bits, as the shader reads them), texel
    (t >> l) << l.  Texels outside the image are clamped first (never used)."""
    a = np.maximum(np.abs(offx), np.abs(offy)).astype(f32)
    e = ((a.view(np.uint32) >> 23) & 0xFF).astype(np.int64) - 127
    lvl = np.clip(e - DEPTH_MIP_OFFSET, 0, DEPTH_MIP_LEVELS)
    iy = (np.clip(ty, 0, h - 1).astype(np.int64) >> lvl) << lvl
    ix = (np.clip(tx, 0, w - 1).astype(np.int64) >> lvl) << lvl
    return iy, ix, lvl
