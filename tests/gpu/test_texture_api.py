"""Renderer.encode_ao: AO of wgpu textures on the caller's device, no read-back
(hbao_wgpu/gpu/external.py has the rules)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import wgpu
from pyglm import glm

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.gpu.external import webgpu_decode
from hbao_wgpu.gpu.raster_camera import proj_reversed_z

from helpers import plane_mesh, read_texture, upload_texture

TU = wgpu.TextureUsage
W, H = 64, 48
SETTINGS = hb.Settings(radius=0.6, depth_encoding="linear")

DEPTH_WGSL = """
@group(0) @binding(0) var<uniform> mvp: mat4x4<f32>;
@vertex fn vs(@location(0) p: vec3<f32>) -> @builtin(position) vec4<f32> { return mvp * vec4<f32>(p, 1.0); }
"""


def _corner():
    """A floor and a wall meeting in a crease, seen from in front and above, with
    background above the wall."""
    mesh = trimesh.util.concatenate(
        [plane_mesh((0, 1, 0), (0, 0, 0), 3.0), plane_mesh((0, 0, 1), (0, 0.5, -1.0), 1.0, u_hint=(0, 1, 0))]
    )
    return mesh, hb.Camera(eye=(0.3, 1.2, 2.5), target=(0, 0.2, -1), near=0.5, far=20, width=W, height=H)


def _matrices(cam):
    """The camera's WebGPU projections: forward Z (glm.perspectiveZO) and reversed Z."""
    fwd = np.array(glm.perspectiveZO(cam.fov_y, cam.aspect, cam.near, cam.far), np.float64)
    return {"forward": fwd, "reversed": np.array(proj_reversed_z(cam), np.float64)}


def render_depth(device, mesh, cam, proj_zo: np.ndarray, reversed_z: bool):
    """A depth32float depth buffer as a WebGPU renderer writes it (depth-only draw)."""
    mvp = (proj_zo @ cam.view_np()).T.astype(np.float32)  # WGSL matrices are column-major
    ub = device.create_buffer_with_data(data=mvp.tobytes(), usage=wgpu.BufferUsage.UNIFORM)
    v = device.create_buffer_with_data(data=np.asarray(mesh.vertices, np.float32), usage=wgpu.BufferUsage.VERTEX)
    f = np.asarray(mesh.faces, np.uint32).ravel()
    ib = device.create_buffer_with_data(data=f, usage=wgpu.BufferUsage.INDEX)
    pipe = device.create_render_pipeline(
        layout="auto",
        vertex={
            "module": device.create_shader_module(code=DEPTH_WGSL),
            "entry_point": "vs",
            "buffers": [
                {"array_stride": 12, "attributes": [{"format": "float32x3", "offset": 0, "shader_location": 0}]}
            ],
        },
        primitive={"topology": "triangle-list"},
        depth_stencil={
            "format": "depth32float",
            "depth_write_enabled": True,
            "depth_compare": "greater" if reversed_z else "less",
        },
    )
    tex = device.create_texture(
        size=(cam.width, cam.height, 1),
        format="depth32float",
        usage=TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING | TU.COPY_SRC,
    )
    enc = device.create_command_encoder()
    rp = enc.begin_render_pass(
        color_attachments=[],
        depth_stencil_attachment={
            "view": tex.create_view(),
            "depth_clear_value": 0.0 if reversed_z else 1.0,
            "depth_load_op": "clear",
            "depth_store_op": "store",
        },
    )
    rp.set_pipeline(pipe)
    rp.set_bind_group(0, device.create_bind_group(layout=pipe.get_bind_group_layout(0), entries=[
        {"binding": 0, "resource": {"buffer": ub}}]))  # fmt: skip
    rp.set_vertex_buffer(0, v)
    rp.set_index_buffer(ib, "uint32")
    rp.draw_indexed(f.size)
    rp.end()
    device.queue.submit([enc.finish()])
    return tex


def out_texture(device, fmt="r32float", size=(W, H)):
    return device.create_texture(size=(*size, 1), format=fmt, usage=TU.STORAGE_BINDING | TU.COPY_SRC | TU.COPY_DST)


def view_distance(d: np.ndarray, m: np.ndarray, clear: float) -> np.ndarray:
    """-z of a WebGPU perspective depth d = -a + b / D (float64), NaN for background: the
    reference decode, written from the matrix and not from the library's Decode."""
    a, b = m[2, 2], m[2, 3]
    dist = b / (d.astype(np.float64) + a)
    return np.where(d == clear, np.nan, dist)


@pytest.mark.parametrize("z", ["forward", "reversed"])
def test_ao_of_a_depth_buffer_is_ao_from_gbuffer_of_it_read_back(renderer, z):
    """The AO written into the caller's texture is the AO of the same depth read back
    and given to ao_from_gbuffer as linear depth (renderer.render_gbuffer_input, what
    hb.ao_from_gbuffer calls, on the same device).  Bound: the two decode the same
    float32 depths, the GPU in float32 (z = -k1 / ((d - far_d) + k0): d - far_d exact,
    k0 and k1 rounded once, so z is within a few ulp), the reference in float64; the
    derived normals (neighbour differences of z) magnify that error by depth / depth
    step between neighbours (~100 here) and the AO follows them.  Measured on lavapipe:
    max 0 forward, 4.2e-7 reversed (mean 6e-9); the bounds leave 200x.  A decode off
    by a term (the other convention, near and far swapped) moves the AO by > 1e-2, and
    a wrong background rule by 1 on the sky."""
    mesh, cam = _corner()
    m = _matrices(cam)[z]
    d = renderer.device
    depth = render_depth(d, mesh, cam, m, reversed_z=z == "reversed")
    out = out_texture(d)
    passes = renderer.encode_ao(None, depth, m, out, settings=SETTINGS)
    ao = read_texture(d, out)
    dist = view_distance(read_texture(d, depth), m, clear=0.0 if z == "reversed" else 1.0)
    ref = renderer.render_gbuffer_input(None, dist, Projection.from_camera(cam), SETTINGS).ao
    assert passes[:2] == ["import_depth", "normals"] and passes[-1] == "export_r32float"
    assert ref.min() < 0.9  # the crease is occluded: the comparison is not 1 == 1
    assert np.abs(ao - ref).max() < 1e-4 and np.abs(ao - ref).mean() < 1e-6


def test_linear_depth_and_normals_go_through_bit_for_bit(renderer):
    """r32float linear depth + rgba32float normals: the same decode (z = -d) and the same
    normal rules as the NumPy upload, so the AO is render_gbuffer_input's bit for bit."""
    mesh, cam = _corner()
    d = renderer.device
    g = renderer.render(mesh, cam, SETTINGS, intermediates=True).gbuffer  # linear: w = -z
    normals = np.concatenate([g[..., :3], np.zeros((H, W, 1), np.float32)], -1)
    out = out_texture(d)
    renderer.encode_ao(
        None, upload_texture(d, g[..., 3], "r32float"), cam, out, normals=upload_texture(d, normals, "rgba32float"),
        settings=SETTINGS, depth_kind="linear",
    )  # fmt: skip
    ref = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, SETTINGS).ao
    assert ref.min() < 0.8
    np.testing.assert_array_equal(read_texture(d, out), ref)


@pytest.mark.parametrize("fmt, step", [("rgba16float", 2.0**-11), ("rgba8unorm", 1 / 255)])
def test_other_output_formats_hold_the_ao_to_their_precision(renderer, fmt, step):
    """rgba16float and rgba8unorm get (ao, ao, ao, 1) in the format's precision: within
    one step of the r32float output (rgba16float: 2^-11 in [0.5, 1)); one step, not
    half, as the float-to-half conversion of a storage write may truncate (lavapipe
    does: measured exactly one step)."""
    mesh, cam = _corner()
    d = renderer.device
    m = _matrices(cam)["forward"]
    depth = render_depth(d, mesh, cam, m, reversed_z=False)
    r32, other = out_texture(d), out_texture(d, fmt)
    renderer.encode_ao(None, depth, m, r32, settings=SETTINGS)
    renderer.encode_ao(None, depth, m, other, settings=SETTINGS)
    raw = d.queue.read_texture({"texture": other}, {"bytes_per_row": W * (8 if fmt == "rgba16float" else 4)}, (W, H, 1))
    px = np.frombuffer(raw, np.float16 if fmt == "rgba16float" else np.uint8).reshape(H, W, 4).astype(np.float64)
    px = px if fmt == "rgba16float" else px / 255
    ao = read_texture(d, r32)
    assert np.abs(px[..., :3] - ao[..., None]).max() <= step + 1e-7
    assert np.all(px[..., 3] == 1.0)


def test_two_calls_in_one_encoder_keep_their_own_constants(renderer):
    """Two encode_ao calls with different radii recorded into one encoder before its
    submit: each output is what it is alone.  The constants travel in the encoder (a
    queue.write_buffer at encode time would let the second call's overwrite the first's
    before either ran)."""
    mesh, cam = _corner()
    d = renderer.device
    m = _matrices(cam)["forward"]
    depth = render_depth(d, mesh, cam, m, reversed_z=False)
    radii = (0.2, 1.0)
    alone = []
    for r in radii:
        out = out_texture(d)
        renderer.encode_ao(None, depth, m, out, settings=SETTINGS.replace(radius=r))
        alone.append(read_texture(d, out))
    enc = d.create_command_encoder()
    outs = [out_texture(d) for _ in radii]
    for r, out in zip(radii, outs, strict=True):
        renderer.encode_ao(enc, depth, m, out, settings=SETTINGS.replace(radius=r))
    d.queue.submit([enc.finish()])
    assert np.abs(alone[0] - alone[1]).max() > 0.05  # the radii give different pictures
    for a, out in zip(alone, outs, strict=True):
        np.testing.assert_array_equal(read_texture(d, out), a)


def _bad_cases(d, m):
    """(name, kwargs overrides, error type, message fragment)."""
    both = TU.TEXTURE_BINDING | TU.STORAGE_BINDING | TU.COPY_DST
    depth_lin = upload_texture(d, np.ones((H, W), np.float32), "r32float", both)
    no_near = m.copy()
    no_near[2, 3] = 0.0  # depth 0 at the eye: no near plane
    return [
        ("depth not a texture", {"depth": np.ones((H, W))}, TypeError, "GPUTexture or GPUTextureView"),
        ("depth format", {"depth": out_texture(d, "rgba8unorm")}, ValueError, "format depth32float"),
        ("linear format", {"depth_kind": "linear"}, ValueError, "format r32float"),
        (
            "depth usage",
            {"depth": d.create_texture(size=(W, H, 1), format="depth32float", usage=TU.RENDER_ATTACHMENT)},
            ValueError,
            "lacks the TEXTURE_BINDING usage",
        ),  # fmt: skip
        (
            "out usage",
            {"out": upload_texture(d, np.ones((H, W), np.float32), "r32float")},
            ValueError,
            "lacks the STORAGE_BINDING usage",
        ),  # fmt: skip
        (
            "out format",
            {"out": d.create_texture(size=(W, H, 1), format="rgba32float", usage=TU.STORAGE_BINDING)},
            ValueError,
            "r32float or rgba16float or rgba8unorm",
        ),  # fmt: skip
        ("out size", {"out": out_texture(d, size=(W, H + 1))}, ValueError, f"the depth texture's size {W}x{H}"),
        ("normals format", {"normals": out_texture(d)}, ValueError, "rgba16float or rgba32float"),
        ("normals size", {"normals": upload_texture(d, np.zeros((H, W + 2, 4)), "rgba32float")}, ValueError, "size"),
        (
            "out is the depth",
            {"depth": depth_lin, "out": depth_lin, "depth_kind": "linear"},
            ValueError,
            "another texture",
        ),  # fmt: skip
        ("depth kind", {"depth_kind": "ogl"}, ValueError, "depth_kind must be one of"),
        ("scene radius", {"settings": SETTINGS.replace(radius_unit="scene")}, ValueError, "radius_unit='view'"),
        ("projection", {"projection": no_near}, ValueError, "depth row"),
        ("projection type", {"projection": "camera"}, TypeError, "(4, 4) matrix"),
        ("encoder", {"encoder": "enc"}, TypeError, "GPUCommandEncoder"),
        ("other device", {"out": out_texture(Renderer().device)}, ValueError, "another device"),
    ]


def test_bad_textures_are_clear_errors_and_encode_nothing(renderer):
    """Every bad input is refused before anything is recorded: the caller's encoder,
    submitted afterwards, leaves `out` as it was."""
    mesh, cam = _corner()
    d = renderer.device
    m = _matrices(cam)["forward"]
    good = {"depth": render_depth(d, mesh, cam, m, reversed_z=False), "projection": m, "settings": SETTINGS}
    out = out_texture(d)
    d.queue.write_texture({"texture": out}, np.full((H, W), 0.25, np.float32), {"bytes_per_row": W * 4}, (W, H, 1))
    for name, over, err, msg in _bad_cases(d, m):
        enc = d.create_command_encoder()
        kw = {"encoder": enc, "out": out, **good, **over}
        with pytest.raises(err, match=msg.replace("(", r"\(").replace(")", r"\)")):
            renderer.encode_ao(**kw)
        d.queue.submit([enc.finish()])
        assert np.all(read_texture(d, out) == 0.25), name


def _reversed_infinite(m: np.ndarray) -> np.ndarray:
    """Reversed Z with the far plane at infinity: d = near / D."""
    m = m.copy()
    m[2, 2:] = (0.0, 0.5)
    return m


@pytest.mark.parametrize(
    "m, dist",
    [
        (np.array(glm.perspectiveZO(1.0, 1.5, 0.5, 20.0)), (0.5, 3.0, 19.0)),  # forward
        (np.array(glm.perspectiveZO(1.0, 1.5, 20.0, 0.5)), (0.5, 3.0, 19.0)),  # reversed
        (_reversed_infinite(np.array(glm.perspectiveZO(1.0, 1.5, 0.5, 20.0))), (0.5, 3.0, 1e5)),
        (np.array(glm.orthoZO(-2.0, 2.0, -1.0, 1.0, -10.0, 10.0)), (-9.0, 0.0, 9.0)),  # pygfx's: near < 0
    ],
)
def test_decode_returns_the_view_depth(m, dist):
    """webgpu_decode (float64 here; the shader is the same formula): the depth the
    matrix gives a point at view distance D decodes to z = -D, up to an orthographic
    shift of z (AO-neutral) that puts every visible point in front of the eye plane."""
    proj, dec = webgpu_decode(m)
    dist = np.asarray(dist)
    clip = m @ np.stack([np.zeros(3), np.zeros(3), -dist, np.ones(3)])
    z = dec.view_z(clip[2] / clip[3], proj.ortho)
    shift = z + dist
    assert np.all(z < 0)
    np.testing.assert_allclose(shift - shift[0], 0.0, atol=1e-9 * dist.max())  # 1e-9: float64 rounding
    assert proj.ortho or shift[0] == pytest.approx(0.0, abs=1e-9 * dist.max())
    np.testing.assert_array_equal(proj.matrix()[:2], m[:2])  # x and y rows as given
