"""wgpu's OpenGL backend on the same machine (Mesa's llvmpipe through EGL): each case of
tests/backend_cases.py renders as on Vulkan within 1e-3, or is refused with a message
that names what the driver lacks.  The GL side runs in a process of its own
(tests/gl_backend_cases.py), since wgpu picks its backends when its instance is made."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hbao_wgpu.camera import Projection

from backend_cases import CASES, scene
from golden_cases import GOLDEN, hardware_difference
from helpers import ON_CI

HERE = Path(__file__).resolve().parent.parent
# Mesa's llvmpipe offers float colour buffers on its core GL context only when asked
FLOAT_BUFFERS = {"MESA_EXTENSION_OVERRIDE": "+GL_ARB_color_buffer_float"}
# GL's rasteriser and GLSL arithmetic differ from Vulkan's in the last bits of the
# G-buffer (view z within 3e-5 here), which the march carries into the AO; measured
# up to 2.5e-4 (two layers) on the demo; 1e-3 is the bound the project holds every backend to
GL_TOL = 1e-3


def _run_gl(tmp_path, inputs: dict, env_extra: dict, drop=()) -> tuple[dict, dict]:
    np.savez(tmp_path / "in.npz", **inputs)
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env.update(env_extra)
    cmd = [sys.executable, str(HERE / "gl_backend_cases.py"), str(tmp_path / "in.npz"), str(tmp_path / "out.npz")]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    out = dict(np.load(tmp_path / "out.npz"))
    errors = json.loads(str(out.pop("errors")))
    if "renderer" in errors and "no OpenGL adapter" in errors["renderer"]:
        if ON_CI:
            pytest.fail(f"CI must run the GL backend checks: {errors['renderer']}", pytrace=False)
        pytest.skip(errors["renderer"])
    return out, errors


@pytest.fixture(scope="module")
def vulkan(renderer):
    """The cases' inputs and their AO on the session's device, with sampled reads (what
    the GL backend runs)."""
    from hbao_wgpu.gpu import Renderer

    r = renderer if renderer.reads == "sampled" else Renderer(renderer.device, reads="sampled")
    mesh, cam = scene()
    g = r.render(mesh, cam, CASES["gbuffer_two_layers"][1], intermediates=True)
    bg2 = np.sum(g.gbuffer2[..., :3] ** 2, -1) < 0.25
    inputs = {
        "normals": g.gbuffer[..., :3],
        "depth": g.gbuffer[..., 3],
        "depth2": np.where(bg2, 0.0, g.gbuffer2[..., 3]).astype(np.float32),
    }
    proj = Projection.from_camera(cam)
    want = {}
    for name, (kind, s) in CASES.items():
        if kind == "mesh":
            want[name] = r.render(mesh, cam, s).ao
        elif kind == "encode_ao":  # encode_ao imports depth as render_gbuffer_input does (test_texture_api.py)
            want[name] = r.render_gbuffer_input(None, inputs["depth"], proj, s).ao
        else:
            normals = None if kind == "depth_only" else inputs["normals"]
            depth2 = inputs["depth2"] if kind == "two_layers" else None
            want[name] = r.render_gbuffer_input(normals, inputs["depth"], proj, s, depth2=depth2).ao
    return inputs, want


@pytest.fixture(scope="module")
def gl(vulkan, tmp_path_factory):
    return _run_gl(tmp_path_factory.mktemp("gl"), vulkan[0], FLOAT_BUFFERS)


@pytest.mark.parametrize("case", CASES)
def test_gl_renders_as_vulkan(vulkan, gl, case):
    got, errors = gl
    assert "renderer" not in errors, errors["renderer"]
    assert case not in errors, errors[case]
    want = vulkan[1][case]
    assert want.min() < 0.9  # occlusion: the comparison is not 1 == 1
    d = np.abs(got[case] - want)
    assert d.max() <= GL_TOL, f"{case}: max {d.max():.3g}, mean {d.mean():.3g}"


def test_gl_renders_the_golden_cases_within_the_hardware_bound(gl):
    """The golden arrays (written on Vulkan) from the GL backend: another compiler of the
    same shaders, held to the bound the golden test holds any other adapter to."""
    got, errors = gl
    assert "golden" not in errors, errors["golden"]
    stored = np.load(GOLDEN)
    keys = [k for k in stored.files if k != "__adapter__"]
    assert keys and all(f"golden:{k}" in got for k in keys)
    differ = [f"{k}: {why}" for k in keys if (why := hardware_difference(got[f"golden:{k}"], stored[k]))]
    assert not differ, differ


def test_gl_reads_sampled_and_refuses_storage_by_name(gl):
    got, errors = gl
    assert str(got["reads"]) == "sampled"  # 'auto' on GL
    assert "OpenGL backend" in errors["storage"] and "function argument" in errors["storage"]


def test_gl_without_float_colour_buffers_is_refused_by_name(vulkan, tmp_path, renderer):
    """llvmpipe's core GL context has no float colour buffers unless asked for them: the
    renderer says so, and what to do, before any GPU work."""
    if "llvmpipe" not in str(renderer.adapter_info.get("device")):
        pytest.skip("what a GL driver offers by default is llvmpipe's here")
    _, errors = _run_gl(tmp_path, vulkan[0], {}, drop=("MESA_EXTENSION_OVERRIDE",))
    assert "renderer" in errors, "llvmpipe's GL offered float colour buffers unasked: the refusal is untested"
    msg = errors["renderer"]
    assert msg.startswith("RuntimeError") and "float colour buffers" in msg and "MESA_EXTENSION_OVERRIDE" in msg
