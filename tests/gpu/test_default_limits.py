"""A device that holds only WebGPU's default limits and no timestamp-query (what a
device made elsewhere, pygfx's or a caller's own, may be): every kind of call renders
on it, with both read kinds, the same AO as on the session's device.  Both devices are
on one adapter and run the same shaders with the same constants, so the AO is compared
bit for bit on any adapter: limits change what is bound, never what is computed."""

from __future__ import annotations

import numpy as np
import pytest
import wgpu

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.gpu.device import request_device
from hbao_wgpu.gpu.limits import WEBGPU_DEFAULT_LIMITS

from helpers import demo, sphere_on_floor, upload_texture

CASES = {
    "half": hb.Settings(radius=1.0, resolution="half"),
    "full": hb.Settings(radius=1.0, resolution="full"),
    "gtao_quarter": hb.Settings(radius=1.0, estimator="gtao", resolution="quarter"),
    "two_layers": hb.Settings(radius=1.0, layers=2),
    "layers_auto": hb.Settings(radius=1.0, layers="auto"),
    "depth_mips": hb.Settings(radius=1.0, depth_mips=True, resolution="full"),
    "steps32_bilateral": hb.Settings(radius=1.0, steps=32, blur="bilateral"),
}

_small = {}


@pytest.fixture(scope="module", params=["sampled", "storage"])
def small(request, renderer):
    """(a Renderer on a default-limits device without timestamps, the session's renderer
    made with the same read kind)."""
    reads = request.param
    if reads not in _small:
        device = request_device(renderer.device.adapter, limits="default", timestamps=False)
        ref = renderer if renderer.reads == reads else Renderer(renderer.device, reads=reads)
        _small[reads] = (Renderer(device, reads=reads), ref)
    return _small[reads]


def test_the_device_holds_exactly_the_defaults(small):
    r, _ = small
    for name in ("max-storage-textures-per-shader-stage", "max-texture-dimension-2d", "max-buffer-size"):
        assert r.device.limits[name] == WEBGPU_DEFAULT_LIMITS[name]
    assert not r.has_timestamps
    assert r.max_side == 8192


@pytest.mark.parametrize("case", CASES)
def test_a_mesh_renders_as_on_the_full_device(small, case):
    r, ref = small
    mesh, cam = demo(96)
    got = r.render(mesh, cam, CASES[case])
    assert got.times_ms is None  # no timestamp-query: no times rather than zeros
    np.testing.assert_array_equal(got.ao, ref.render(mesh, cam, CASES[case]).ao)


@pytest.mark.parametrize("kind", ["normals", "depth_only", "two_layers"])
def test_a_gbuffer_from_elsewhere_renders_as_on_the_full_device(small, kind):
    r, ref = small
    mesh, cam = sphere_on_floor()
    layers = 2 if kind == "two_layers" else 1
    s = hb.Settings(radius=1.5, depth_encoding="linear", layers=layers, resolution="full")
    g = ref.render(mesh, cam, s, intermediates=True)
    normals = None if kind == "depth_only" else g.gbuffer[..., :3]
    depth2 = None
    if layers == 2:  # the peel's layer 2 as ao_from_gbuffer takes it (background: 0 for linear depth)
        depth2 = np.where(np.sum(g.gbuffer2[..., :3] ** 2, -1) < 0.25, 0.0, g.gbuffer2[..., 3]).astype(np.float32)
    proj = Projection.from_camera(cam)
    got = r.render_gbuffer_input(normals, g.gbuffer[..., 3], proj, s, depth2=depth2).ao
    want = ref.render_gbuffer_input(normals, g.gbuffer[..., 3], proj, s, depth2=depth2).ao
    assert want.min() < 0.9  # occlusion: not 1 == 1
    np.testing.assert_array_equal(got, want)


def test_encode_ao_renders_as_on_the_full_device(small):
    r, ref = small
    mesh, cam = demo(64)
    s = hb.Settings(radius=1.0, depth_encoding="linear")
    depth = ref.render(mesh, cam, s, intermediates=True).gbuffer[..., 3]
    out = {}
    for name, rr in (("small", r), ("ref", ref)):
        d = rr.device
        tex = d.create_texture(
            size=(cam.width, cam.height, 1),
            format="r32float",
            usage=wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC,
        )
        rr.encode_ao(None, upload_texture(d, depth, "r32float"), cam, tex, settings=s, depth_kind="linear")
        out[name] = np.asarray(d.queue.read_texture(
            {"texture": tex}, {"bytes_per_row": 4 * cam.width, "rows_per_image": cam.height},
            (cam.width, cam.height, 1),
        ).cast("f")).reshape(cam.height, cam.width)  # fmt: skip
    assert out["ref"].min() < 0.9
    np.testing.assert_array_equal(out["small"], out["ref"])


def test_storage_reads_fit_the_default_storage_texture_limit(renderer):
    """Every pass of the storage form binds at most 4 storage textures in its compute
    stage (WebGPU's default); a pass over it would make reads='storage' refuse such a
    device and 'auto' fall back to sampled reads."""
    r = renderer if renderer.reads == "storage" else Renderer(renderer.device, reads="storage")
    assert r.storage_textures_needed <= WEBGPU_DEFAULT_LIMITS["max-storage-textures-per-shader-stage"]
    assert r.storage_textures_needed >= 3  # counted: the HBAO pass alone binds view z, layer 2 and its output


def test_storage_reads_refuse_a_device_too_small_by_name(renderer, monkeypatch):
    """A device whose stage holds fewer storage textures than the storage form binds:
    reads='storage' is refused naming the limit, 'auto' falls back to sampled reads."""
    monkeypatch.setattr(Renderer, "max_storage_textures", property(lambda self: 2))
    with pytest.raises(ValueError, match="max-storage-textures-per-shader-stage"):
        Renderer(renderer.device, reads="storage")
    if renderer.adapter_info.get("adapter_type") == "CPU":  # where 'auto' would pick storage
        assert Renderer(renderer.device, reads="auto").reads == "sampled"
