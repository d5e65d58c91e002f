"""The cases every backend must render as Vulkan does (tests/gpu/test_gl_backend.py; on
wgpu's OpenGL backend through tests/gl_backend_cases.py): mesh renders, G-buffers from
elsewhere and encode_ao.  No wgpu instance is made here, so both sides import it."""

from __future__ import annotations

import hbao_wgpu as hb

R = 1.0
_LINEAR = dict(radius=R, depth_encoding="linear", resolution="full")

# name: (what is rendered, settings)
CASES = {
    "half": ("mesh", hb.Settings(radius=R, resolution="half")),
    "full": ("mesh", hb.Settings(radius=R, resolution="full")),
    "gtao_quarter": ("mesh", hb.Settings(radius=R, estimator="gtao", resolution="quarter")),
    "two_layers": ("mesh", hb.Settings(radius=R, layers=2)),
    "layers_auto": ("mesh", hb.Settings(radius=R, layers="auto")),
    "depth_mips": ("mesh", hb.Settings(radius=R, depth_mips=True, resolution="full")),
    "steps32_bilateral": ("mesh", hb.Settings(radius=R, steps=32, blur="bilateral")),
    "gbuffer_normals": ("normals", hb.Settings(**_LINEAR)),
    "gbuffer_depth_only": ("depth_only", hb.Settings(**_LINEAR)),
    "gbuffer_two_layers": ("two_layers", hb.Settings(**_LINEAR, layers=2)),
    "encode_ao": ("encode_ao", hb.Settings(**_LINEAR)),
}


def scene():
    """The demo scene at 96 x 72: small enough for CI, large enough that every case occludes."""
    return hb.demo_scene(), hb.demo_camera(96, 72)
