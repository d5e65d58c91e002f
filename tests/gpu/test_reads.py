"""Renderer(reads=...): the compute passes read their r32float textures as sampled or as
read-only storage textures (wgsl/reads_sampled.wgsl, wgsl/reads_storage.wgsl).  The two
load the same texel values, so every output must match bit for bit; 'auto' picks
storage on a CPU adapter (where it is faster) and sampled on a GPU."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer, shader_source
from hbao_wgpu.gpu.renderer import resolve_reads

# One setting per code path that reads an r32float texture with load_r32: the HBAO pass
# at each AO resolution (the upsample reads view z and AO), both blurs, GTAO, the
# view-z MIP chain, two layers (layer pair, the layer probe) and an orthographic view.
CASES = {
    "defaults": hb.Settings(),
    "full_bilateral": hb.Settings(resolution="full", blur="bilateral"),
    "quarter_gaussian": hb.Settings(resolution="quarter", blur="gaussian"),
    "gtao": hb.Settings(estimator="gtao"),
    "depth_mips": hb.Settings(depth_mips=True, resolution="full"),
    "two_layers": hb.Settings(layers=2),
    "layers_auto": hb.Settings.preset("medium"),
}


@pytest.fixture(scope="module")
def both(renderer):
    """The session's renderer and one with the other kind of reads, on the same device."""
    other = "sampled" if renderer.reads == "storage" else "storage"
    return {renderer.reads: renderer, other: Renderer(renderer.device, reads=other)}


def _outputs(res) -> dict:
    return {"ao": res.ao, "raw_ao": res.raw_ao, "gbuffer": res.gbuffer}


@pytest.mark.parametrize("name", CASES)
def test_sampled_and_storage_reads_give_the_same_ao(both, name):
    mesh, cam = hb.demo_scene(), hb.demo_camera(96, 72)
    got = {k: _outputs(r.render(mesh, cam, CASES[name], intermediates=True)) for k, r in both.items()}
    for key in ("ao", "raw_ao", "gbuffer"):
        # exact: both kinds load the same float32 texels, and nothing else differs
        np.testing.assert_array_equal(got["storage"][key], got["sampled"][key], err_msg=f"{name}: {key}")


def test_reads_agree_on_an_orthographic_view_and_a_gbuffer_from_elsewhere(both):
    cam = hb.Camera(eye=(2.6, 2.2, 3.0), target=(0, 0.4, 0), ortho=(1.9, 1.5), width=80, height=64)
    ortho = {k: r.render(hb.demo_scene(), cam, hb.Settings(blur="bilateral")).ao for k, r in both.items()}
    np.testing.assert_array_equal(ortho["storage"], ortho["sampled"])
    g = both["sampled"].render(hb.demo_scene(), hb.demo_camera(80, 64), intermediates=True).gbuffer
    proj = hb.demo_camera(80, 64)
    own = {k: r.render_gbuffer_input(None, g[..., 3], proj).ao for k, r in both.items()}  # normals derived
    np.testing.assert_array_equal(own["storage"], own["sampled"])


def test_auto_reads_storage_on_a_cpu_adapter_and_sampled_on_a_gpu(renderer):
    kind = renderer.adapter_info.get("adapter_type")
    # the session's renderer may be made with a read kind of its own (HBAO_TEST_READS)
    assert Renderer(renderer.device).reads == ("storage" if kind == "CPU" else "sampled")
    assert resolve_reads("auto", {"adapter_type": "CPU", "backend_type": "OpenGL"}) == "sampled"
    assert resolve_reads("auto", {"adapter_type": "DiscreteGPU"}) == "sampled"
    assert resolve_reads("auto", {"adapter_type": "IntegratedGPU"}) == "sampled"
    assert resolve_reads("auto", {"adapter_type": "CPU"}) == "storage"
    assert resolve_reads("sampled", {"adapter_type": "CPU"}) == "sampled"


def test_a_bad_reads_value_is_refused_with_what_is_allowed(renderer):
    with pytest.raises(ValueError, match=r"reads must be one of 'auto', 'sampled', 'storage', not 'texture'"):
        Renderer(renderer.device, reads="texture")
    with pytest.raises(TypeError, match="reads must be a str"):
        Renderer(renderer.device, reads=None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="reads must be one of 'sampled', 'storage'"):
        shader_source("hbao", "auto")


def test_each_kind_of_shader_declares_its_own_binding_type():
    storage, sampled = shader_source("hbao", "storage"), shader_source("hbao", "sampled")
    assert "alias TexR32 = texture_storage_2d<r32float, read>;" in storage
    assert "alias TexR32 = texture_2d<f32>;" in sampled
    for src in (storage, sampled):
        assert "var zbuf: TexR32;" in src and "textureLoad(zbuf" not in src  # every view-z read through load_r32
