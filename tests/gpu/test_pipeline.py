"""The package and its plumbing: the installed copy, the generated constants block, matrix
upload, the CI adapter, the README's settings table, submission and file writes."""

from __future__ import annotations

import importlib.resources
import os
import re

import numpy as np
import pytest
import trimesh
from pyglm import glm

import hbao_wgpu as hb
from hbao_wgpu.params import PARAMS_DTYPE

from helpers import ON_CI, REPO, demo

# ---------------------------------------------------------------- packaging


def test_tests_use_the_installed_package():
    """The package under test is the installed copy, and its shaders came with it."""
    repo = str(REPO)
    assert not os.path.abspath(hb.__file__).startswith(os.path.join(repo, "hbao_wgpu")), hb.__file__
    names = {p.name for p in (importlib.resources.files("hbao_wgpu") / "wgsl").iterdir()}
    assert {"common.wgsl", "depth.wgsl", "gbuffer.wgsl", "hbao.wgsl", "blur.wgsl", "linearize_depth.wgsl"} <= names


def test_params_struct_is_generated_into_every_compute_shader(renderer):
    """struct Params comes from PARAMS_DTYPE alone, and the device agrees on its size:
    a pipeline whose shader read a field past the buffer would fail validation."""
    from hbao_wgpu.gpu import shader_source

    for name in ("linearize_depth", "hbao", "blur"):
        body = re.search(r"struct Params \{(.*?)\};", shader_source(name), re.S).group(1)
        names = re.findall(r"^\s*(\w+)\s*:\s*f32", body, re.M)
        assert tuple(names) == PARAMS_DTYPE.names, name
    assert PARAMS_DTYPE.itemsize % 16 == 0  # a uniform block is a multiple of 16 bytes


def test_mat4_upload_is_column_major():
    from hbao_wgpu.gpu.raster_camera import mat4_bytes

    m = glm.perspective(glm.radians(60.0), 1.5, 0.1, 10.0)
    assert mat4_bytes(m) == m.to_bytes()  # PyGLM's own bytes are column-major, as WGSL wants
    a = np.frombuffer(mat4_bytes(m), np.float32).reshape(4, 4)  # a[col][row]
    assert a[3][2] == pytest.approx(np.array(m)[2, 3])  # column 3, row 2 holds -2fn/(f-n)
    assert a[2][3] == -1.0


# ---------------------------------------------------------------- CI / adapter


@pytest.mark.skipif(not ON_CI, reason="only CI must run on lavapipe")
def test_ci_runs_on_lavapipe(renderer):
    info = renderer.adapter_info
    assert "llvmpipe" in (info.get("device", "") + info.get("vendor", "")).lower(), info


# ---------------------------------------------------------------- CLI


def test_readme_settings_table_is_current():
    """The README's settings table is the one Settings generates (no drift)."""
    readme = str(REPO / "README.md")
    with open(readme) as f:
        assert hb.Settings.table_markdown() in f.read()


def test_submitted_renders_stay_valid_until_read(renderer):
    """Two renders queued before either is read (the batch's overlap) give the same
    arrays as renders read back at once: each submission has its own staging buffers."""
    mesh, cam = demo()
    other = hb.Camera(eye=(-2.0, 1.5, 3.0), target=(0, 0.4, 0), width=cam.width, height=cam.height)
    s = hb.Settings()
    a_ref, b_ref = renderer.render(mesh, cam, s, True), renderer.render(mesh, other, s, True)
    pa = renderer.submit(mesh, cam, s, intermediates=True)
    pb = renderer.submit(mesh, other, s, intermediates=True)
    b, a = pb.result(), pa.result()  # read in the other order
    assert not np.array_equal(a_ref.ao, b_ref.ao)
    for got, ref in ((a, a_ref), (b, b_ref)):
        np.testing.assert_array_equal(got.ao, ref.ao)
        np.testing.assert_array_equal(got.raw_ao, ref.raw_ao)
        np.testing.assert_array_equal(got.gbuffer, ref.gbuffer)
    assert pa.result() is a  # read once


def test_mesh_changed_in_place_is_rendered_anew(renderer):
    """No stale upload: editing a trimesh in place between renders changes the image."""
    box = trimesh.creation.box(extents=(1, 1, 1))
    cam = hb.Camera(eye=(2, 2, 2), width=24, height=24)
    a = renderer.render(box, cam, intermediates=True).gbuffer
    box.apply_translation((0.3, 0, 0))
    b = renderer.render(box, cam, intermediates=True).gbuffer
    assert not np.array_equal(a, b)


@pytest.mark.parametrize("bad", [{"radius": 1.0}, "high", 3])
def test_settings_of_the_wrong_type_raise_before_gpu_work(renderer, monkeypatch, bad):
    monkeypatch.setattr(renderer, "upload", lambda *a: pytest.fail("mesh uploaded before the check"))
    with pytest.raises(TypeError, match="settings must be a hbao_wgpu.Settings"):
        renderer.render(trimesh.creation.box(), hb.Camera(width=8, height=8), bad)


def test_atomic_write_temporaries_are_recognised(tmp_path, monkeypatch):
    """A temporary left by a killed writer is found by is_temporary (the batch removes them)."""
    from hbao_wgpu import files

    seen = []
    files.atomic_write(
        str(tmp_path / "a.png"), lambda tmp: (seen.append(os.path.basename(tmp)), open(tmp, "w").close()), ".png"
    )
    assert files.is_temporary(seen[0]) and not files.is_temporary("a.png") and not files.is_temporary("x.tmp.png")
    assert os.listdir(tmp_path) == ["a.png"]
