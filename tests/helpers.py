"""Helpers shared by the test folders (on sys.path through pytest's `pythonpath`).

Scenes, tolerances and comparisons that several test files use live here once.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb

REPO = Path(__file__).resolve().parent.parent
ON_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")

# Tolerances for GPU vs twin.  Both run the same float32 arithmetic on the same
# G-buffer and noise; what differs is the last bits of transcendental functions
# (sin/atan2/acos in LLVM's and NumPy's libm).  Measured on lavapipe over the three
# scenes of tests/gpu/test_march.py: HBAO max 4e-7, mean 2e-8; GTAO max 1.1e-4,
# mean 1.4e-5 (GTAO goes through acos and cos(2h - n), which amplify last-bit
# differences).  The bounds leave 10-2000x headroom for other drivers; a sample
# landing in another texel or a horizon test flipping on one pixel changes it by
# >= 1e-2 and fails them, so do a wrong sign, an off-by-one or a missing term.
# Blur: only summation order differs.  GTAO with two layers ("gtao2") bins each
# segment end's angle through acos and cos(2h - n): an end that last-bit rounding moves
# across a bin edge covers one bin more or less, 1/32 of a slice side's arc, about
# 0.004 of the AO with 8 directions; the bound allows two such flips at a pixel, and
# the mean stays GTAO's (a wrong bin map or weight moves every pixel).
TOL = {"hbao": (1e-3, 1e-5), "gtao": (2e-3, 1e-4), "gtao2": (1e-2, 1e-4), "blur": (1e-5, 1e-6)}


def demo(size: int = 96, height: int | None = None):
    """The built-in demo scene and its camera at size x height."""
    return hb.demo_scene(), hb.demo_camera(size, height or size)


def sphere_on_floor():
    """A unit sphere resting on an 8 x 8 floor, seen from above and in front."""
    floor = trimesh.creation.box(extents=(8, 0.1, 8))
    floor.apply_translation((0, -0.05, 0))
    sph = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    sph.apply_translation((0, 1, 0))
    mesh = trimesh.util.concatenate([floor, sph])
    return mesh, hb.Camera(eye=(0, 4, 5), target=(0, 0.5, 0), near=0.5, far=30, width=96, height=80)


# The accuracy tests' sampling: many directions and steps, no randomisation, no bias,
# no blur, no pixel clamp, so what remains is the estimator's own error.
ACCURATE = hb.Settings(
    directions=32,
    steps=32,
    radius=1.0,
    max_radius_px=4096.0,
    bias_deg=0.0,
    rotate=False,
    jitter=False,
    noise="none",
    blur="none",
)
# estimator -> (the ray tracer's estimand it is scored against, attenuation)
ESTIMATORS = {"hbao": ("uniform", True), "gtao": ("cosine", False)}


def scaled_view(mesh, camera, k: float):
    """The mesh and camera (eye, target, near, far) scaled by k: the same picture."""
    m = mesh.copy()
    m.apply_scale(k)
    scaled = dict(eye=tuple(np.multiply(camera.eye, k)), target=tuple(np.multiply(camera.target, k)))
    return m, dataclasses.replace(camera, **scaled, near=camera.near * k, far=camera.far * k)


def quad(z_world: float, half: float = 1000.0) -> trimesh.Trimesh:
    """A square of side 2*half in the plane z = z_world."""
    v = np.array([[-half, -half, z_world], [half, -half, z_world], [half, half, z_world], [-half, half, z_world]])
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def plane_mesh(normal, point, half, u_hint=(1.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """A square of side 2*half in the plane through `point` with `normal`."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(n, u_hint)
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(n, (0.0, 0.0, 1.0))
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    c = np.asarray(point, float)
    v = np.array([c + half * (a * u + b * w) for a, b in [(-1, -1), (1, -1), (1, 1), (-1, 1)]])
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def fg_mask(g: np.ndarray) -> np.ndarray:
    """Foreground texels of a G-buffer (non-zero normal)."""
    return np.sum(g[..., :3] ** 2, -1) >= 0.25


def twin_inputs(camera, settings):
    """The Params record (at the settings' AO resolution) and noise texture the twin
    needs for this camera and settings."""
    from hbao_wgpu.camera import Projection
    from hbao_wgpu.noise import noise_texture
    from hbao_wgpu.params import gpu_constants, resolution_factor

    settings = settings.for_size(camera.width, camera.height)  # resolution 'auto', as the renderer
    f = resolution_factor(settings)
    p = gpu_constants(settings, Projection.from_camera(camera), camera.width, camera.height, f)
    return p, noise_texture(settings.noise, 64, settings.noise_seed)


def compare(gpu, cpu, max_tol, mean_tol, save=None, what=""):
    """Assert |gpu - cpu| <= max_tol everywhere and <= mean_tol on average; on failure
    write gpu/twin/diff images with `save` (the save_failure_images fixture)."""
    assert gpu.shape == cpu.shape, (gpu.shape, cpu.shape)
    assert np.all(np.isfinite(gpu)) and np.all(np.isfinite(cpu)), f"{what}: non-finite values"
    d = np.abs(gpu.astype(np.float64) - cpu.astype(np.float64))
    if not (d.max() <= max_tol and d.mean() <= mean_tol):
        where = save(gpu=gpu, twin=cpu, diff=d) if save is not None else "(not saved)"
        pytest.fail(
            f"{what}: GPU vs twin max |diff| {d.max():.3g} (tol {max_tol}), "
            f"mean {d.mean():.3g} (tol {mean_tol}); images in {where}"
        )
    return d


def interleaved_medians(fn_a, fn_b, n):
    """Medians of n alternating runs of two timed callables (alternating, so load from
    other processes on the machine hits both alike)."""
    a, b = [], []
    fn_a(), fn_b()  # warm-up: pipelines, textures, driver caches
    for _ in range(n):
        a.append(fn_a())
        b.append(fn_b())
    return float(np.median(a)), float(np.median(b))


def read_texture(device, tex, channels: int = 1) -> np.ndarray:
    """A float32 texture (r32float, depth32float or rgba32float) as an (H, W[, 4]) array."""
    w, h = tex.width, tex.height
    bpr = -(-w * 4 * channels // 256) * 256
    raw = np.frombuffer(device.queue.read_texture({"texture": tex}, {"bytes_per_row": bpr}, (w, h, 1)), np.float32)
    a = raw.reshape(h, bpr // 4)[:, : w * channels]
    return a.reshape(h, w, channels) if channels > 1 else a


def upload_texture(device, a: np.ndarray, fmt: str, usage=None):
    """An (H, W[, C]) array in a new texture of format `fmt` (TEXTURE_BINDING | COPY_DST by default)."""
    import wgpu

    usage = usage if usage is not None else wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST
    h, w = a.shape[:2]
    tex = device.create_texture(size=(w, h, 1), format=fmt, usage=usage)
    data = np.ascontiguousarray(a, np.float16 if fmt == "rgba16float" else np.float32)
    device.queue.write_texture({"texture": tex}, data, {"bytes_per_row": data.nbytes // h}, (w, h, 1))
    return tex
