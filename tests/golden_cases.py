"""The golden cases: small AO arrays that a refactor must reproduce bit for bit.

`python tests/golden_cases.py` (with the package installed) renders every case and
writes tests/data/golden.npz together with the adapter it ran on; the golden test
(tests/gpu/test_golden.py) renders the same cases and compares the arrays exactly.
Bit equality only means something on the adapter that wrote the file; on another one
the test holds the arrays to the hardware bound below (hardware_difference).  A change
that alters outputs on purpose regenerates the file in the same commit and says why in
its message.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

import hbao_wgpu as hb

GOLDEN = Path(__file__).resolve().parent / "data" / "golden.npz"
SIZE = 64


def _scenes():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    sphere.apply_translation((0.0, 0.5, 0.0))
    floor = trimesh.creation.box(extents=(4.0, 0.1, 4.0))
    floor.apply_translation((0.0, -0.05, 0.0))
    ring = trimesh.creation.annulus(r_min=0.2, r_max=0.5, height=0.3, sections=24)
    ring.apply_translation((0.0, 0.15, 0.0))
    box = trimesh.creation.box(extents=(0.5, 1.0, 0.5))
    box.apply_translation((0.6, 0.5, -0.4))
    return {
        "demo": (hb.demo_scene(), hb.demo_camera(SIZE, SIZE)),
        "sphere_floor": (
            [sphere, floor],
            hb.Camera(eye=(1.8, 1.5, 2.2), target=(0, 0.3, 0), fov_y_deg=45, near=0.1, far=20, width=SIZE, height=SIZE),
        ),
        "ring_box": (
            [ring, box, floor],
            hb.Camera(
                eye=(-1.5, 2.0, 1.8),
                target=(0.1, 0.2, 0),
                fov_y_deg=55,
                near=0.05,
                far=30,
                width=SIZE + 16,
                height=SIZE,
            ),
        ),
    }


SETTINGS = {
    "default": hb.Settings(),
    "gtao_bilateral": hb.Settings(estimator="gtao", blur="bilateral", blur_passes=3, radius=0.8),
    "wide_linear": hb.Settings(
        blur="gaussian_wide", blur_passes=4, depth_encoding="linear", noise="white", noise_seed=3, bias_deg=10.0
    ),
    "plain": hb.Settings(rotate=False, jitter=False, snap=False, attenuation=False, blur="none", directions=4, steps=3),
    "gtao_noatt_gauss": hb.Settings(estimator="gtao", attenuation=False, blur="gaussian", blur_passes=1, noise="none"),
    # explicit, not a preset: re-deriving the presets from a new benchmark run must not
    # change what the refactor guard holds
    "d16s16_bilateral": hb.Settings(directions=16, steps=16, bias_deg=0.0, max_radius_px=256.0, blur="bilateral"),
    "half_gtao": hb.Settings(resolution="half", estimator="gtao"),
    "quarter_bilateral": hb.Settings(resolution="quarter", blur="bilateral"),
}


# On an adapter other than the one that wrote the file, the same shaders round
# transcendental functions and fuse multiply-adds their own way: the AO moves by a few
# ulps almost everywhere, and by more only at the few texels where a sample sits on a
# threshold (the radius, a texel snap).  Held to: mean |diff| <= 1e-4, at most 0.5% of
# texels beyond 1e-3, none beyond 0.05 (wgpu's OpenGL backend on llvmpipe: max 1.1e-4,
# tests/gpu/test_gl_backend.py).
HW_MEAN, HW_TEXEL, HW_SHARE, HW_MAX = 1e-4, 1e-3, 0.005, 0.05


def hardware_difference(a: np.ndarray, b: np.ndarray) -> str | None:
    """What exceeds the bound on another adapter's difference (above), or None."""
    if a.shape != b.shape:
        return f"shape {a.shape} against {b.shape}"
    d = np.abs(a.astype(np.float64) - b)
    if d.mean() > HW_MEAN or (d > HW_TEXEL).mean() > HW_SHARE or d.max() > HW_MAX:
        return f"mean {d.mean():.3g}, {100 * (d > HW_TEXEL).mean():.2f}% beyond {HW_TEXEL:g}, max {d.max():.3g}"
    return None


def render_cases() -> dict[str, np.ndarray]:
    """Every case's ao and raw_ao (and, for the own-G-buffer path, its input's AO)."""
    out = {}
    for sname, (mesh, cam) in _scenes().items():
        for kname, s in SETTINGS.items():
            res = hb.render(mesh, cam, s, intermediates=True)
            out[f"{sname}/{kname}/ao"] = res.ao
            out[f"{sname}/{kname}/raw_ao"] = res.raw_ao
            if kname in ("default", "gtao_bilateral"):
                g = res.gbuffer
                own = hb.ao_from_gbuffer(g[..., :3], g[..., 3], cam, s)
                out[f"{sname}/{kname}/own_gbuffer_ao"] = own.ao
    return out


def adapter_key() -> str:
    from hbao_wgpu.gpu import default_renderer

    info = default_renderer().adapter_info
    return f"{info.get('device')} | {info.get('description')} | {info.get('backend_type')}"


if __name__ == "__main__":
    arrays = render_cases()
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(GOLDEN, __adapter__=np.array(adapter_key()), **arrays)
    print(f"wrote {len(arrays)} arrays to {GOLDEN} ({GOLDEN.stat().st_size} bytes) on {adapter_key()}", file=sys.stderr)
