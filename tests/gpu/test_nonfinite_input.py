"""Issue 24: a caller's texture holding NaN or Inf bit patterns (encode_ao,
wgsl/import_depth.wgsl) is background there, by the exponent bits and not by a
comparison that a compiler's fast math may fold away."""

from __future__ import annotations

import numpy as np
import wgpu

import hbao_wgpu as hb

from helpers import plane_mesh, read_texture, upload_texture

W, H = 32, 24
SETTINGS = hb.Settings(radius=0.6, depth_encoding="linear", blur="none")
# quiet and signalling NaN, a negative NaN with every payload bit set, +Inf, -Inf
NON_FINITE = np.array([0x7FC00000, 0x7F800001, 0xFFFFFFFF, 0x7F800000, 0xFF800000], np.uint32).view(np.float32)


def _crease():
    """A floor and a wall meeting in a crease: occluded texels next to the ones spoiled."""
    import trimesh

    mesh = trimesh.util.concatenate(
        [plane_mesh((0, 1, 0), (0, 0, 0), 3.0), plane_mesh((0, 0, 1), (0, 0.5, -1.0), 1.0, u_hint=(0, 1, 0))]
    )
    return mesh, hb.Camera(eye=(0.3, 1.2, 2.5), target=(0, 0.2, -1), near=0.5, far=20, width=W, height=H)


def _encode(renderer, depth: np.ndarray, normals: np.ndarray | None, cam) -> np.ndarray:
    d = renderer.device
    usage = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
    out = d.create_texture(size=(W, H, 1), format="r32float", usage=usage)
    nt = None if normals is None else upload_texture(d, normals, "rgba32float")
    renderer.encode_ao(None, upload_texture(d, depth, "r32float"), cam, out, normals=nt, settings=SETTINGS,
                       depth_kind="linear")  # fmt: skip
    return read_texture(d, out)


def test_non_finite_depth_and_normals_are_background(renderer):
    """Texels whose linear depth (or, with normals given, whose normal) is NaN or Inf
    give the AO of the same image with background (depth 0) there, bit for bit."""
    mesh, cam = _crease()
    g = renderer.render(mesh, cam, SETTINGS, intermediates=True).gbuffer  # linear: w = -z
    depth, normals = g[..., 3].copy(), np.concatenate([g[..., :3], np.zeros((H, W, 1), np.float32)], -1)
    rng = np.random.default_rng(0)
    spoiled = np.flatnonzero(depth.reshape(-1) > 0)
    spoiled = rng.choice(spoiled, size=len(spoiled) // 4, replace=False)
    bad_depth, bad_normals, clean = depth.copy(), normals.copy(), depth.copy()
    half = len(spoiled) // 2
    assert half > 20  # enough surface texels spoiled, each kind several times
    bad_depth.reshape(-1)[spoiled[:half]] = np.resize(NON_FINITE, half)
    bad_normals.reshape(-1, 4)[spoiled[half:], rng.integers(0, 3, len(spoiled) - half)] = np.resize(
        NON_FINITE, len(spoiled) - half
    )
    clean.reshape(-1)[spoiled] = 0.0
    ref = _encode(renderer, clean, normals, cam)
    assert ref.min() < 0.8 and (ref[clean == 0] == 1).all()  # occlusion next to background texels
    np.testing.assert_array_equal(_encode(renderer, bad_depth, bad_normals, cam), ref)
    # without normals, a non-finite depth alone (the normals pass derives the rest)
    only_depth = clean.copy()
    only_depth.reshape(-1)[spoiled] = np.resize(NON_FINITE, len(spoiled))
    np.testing.assert_array_equal(_encode(renderer, only_depth, None, cam), _encode(renderer, clean, None, cam))
