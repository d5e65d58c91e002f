"""The G-buffer pass and the depth reconstruction: what it draws, the normals and view z it
stores, and the reconstruction of positions from depth in NumPy and WGSL alike."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.params import gpu_constants
from hbao_wgpu.validation import twin

from helpers import quad

# ---------------------------------------------------------------- G-buffer


@pytest.mark.parametrize("encoding", ["ogl", "linear"])
@pytest.mark.parametrize("dist_frac", [1.001, 0.5, 0.999])
def test_whole_frustum_is_drawn(renderer, encoding, dist_frac):
    """A plane just behind near, in the middle, and just before far is drawn: WebGPU's
    [0, w] clip range does not cut away the near half of the OpenGL frustum."""
    cam = hb.Camera(eye=(0, 0, 0), target=(0, 0, -1), near=1.0, far=100.0, width=16, height=16)
    z = -(cam.near * dist_frac if dist_frac > 1 else cam.far * dist_frac)
    s = hb.Settings(depth_encoding=encoding, blur="none")
    res = renderer.render(quad(z), cam, s, intermediates=True)
    g = res.gbuffer
    assert np.all(np.abs(g[..., 2] - 1.0) < 1e-6), "every pixel sees the plane, normal +z"
    zr = twin.view_z(gpu_constants(s, Projection.from_camera(cam), 16, 16), g[..., 3], encoding)
    # float32 depth: 'ogl' loses precision near far (relative error ~ eps * z (f - n) / (f n)); 2e-3 covers z = 99.9
    np.testing.assert_allclose(zr, z, rtol=2e-3 if encoding == "ogl" else 1e-6)


def test_gbuffer_normals_and_positions_match_analytic_plane(renderer):
    """A tilted plane: the G-buffer normal is the plane's view-space normal and the
    reconstructed position of each pixel is the ray-plane intersection."""
    cam = hb.Camera(eye=(0.3, 2.0, 4.0), target=(0, 0, 0), near=0.1, far=50, width=40, height=30)
    n_world = np.array([0.2, 1.0, 0.1]) / np.linalg.norm([0.2, 1.0, 0.1])
    u = np.cross(n_world, [1, 0, 0])
    u /= np.linalg.norm(u)
    w = np.cross(n_world, u)
    verts = np.array([a * u * 40 + b * w * 40 for a, b in [(-1, -1), (1, -1), (1, 1), (-1, 1)]])
    plane = trimesh.Trimesh(verts, [[0, 1, 2], [0, 2, 3]], process=False)
    s = hb.Settings(blur="none")
    g = renderer.render(plane, cam, s, intermediates=True).gbuffer
    fg = np.sum(g[..., :3] ** 2, -1) > 0.25
    assert fg.mean() > 0.5  # most of the image sees the plane (above its horizon is background)
    V = cam.view_np()
    n_view = V[:3, :3] @ n_world
    n_view *= np.sign(np.dot(n_view, -(V @ [0, 0, 0, 1])[:3]))  # facing the camera
    assert np.max(np.abs(g[fg][:, :3] - n_view)) < 1e-4  # float32 derivatives of a large plane
    eye, dirs = cam.pixel_rays()
    tpar = -np.dot(eye, n_world) / (dirs @ n_world)
    hit_view = ((eye + dirs * tpar[..., None]) @ V[:3, :3].T) + V[:3, 3]
    pos = twin.reconstruct(g, gpu_constants(s, Projection.from_camera(cam), 40, 30), "ogl")
    rel = np.linalg.norm(pos - hit_view, axis=-1)[fg] / np.linalg.norm(hit_view, axis=-1)[fg]
    assert rel.max() < 1e-4, rel.max()  # float32 non-linear depth at these distances: ~1e-5


# ---------------------------------------------------------------- reconstruction


@pytest.mark.parametrize("encoding", ["ogl", "linear"])
def test_reconstruction_round_trip_numpy(encoding):
    """Known view positions -> encoded depth (the G-buffer formula) -> positions."""
    cam = hb.Camera(fov_y_deg=70, near=0.5, far=50, width=33, height=21)
    proj = np.array(cam.proj_gl(), dtype=np.float64)
    rng = np.random.default_rng(1)
    s_ndc, t_ndc = cam.pixel_ndc()
    z = -rng.uniform(0.6, 40, size=s_ndc.shape)
    th = math.tan(cam.fov_y / 2)
    truth = np.stack([s_ndc * th * cam.aspect * -z, t_ndc * th * -z, z], -1)
    clip = np.concatenate([truth, np.ones_like(z)[..., None]], -1) @ proj.T
    d = clip[..., 2] / clip[..., 3] * 0.5 + 0.5 if encoding == "ogl" else -z
    g = np.zeros(z.shape + (4,), np.float32)
    g[..., 2] = 1.0
    g[..., 3] = d
    pos = twin.reconstruct(g, gpu_constants(hb.Settings(), Projection.from_camera(cam), 33, 21), encoding)
    err = np.linalg.norm(pos - truth, axis=-1) / -z
    # float32 ogl depth near 1 has spacing 6e-8; dz/z = dd * z (f - n) / (f n) -> ~5e-6 at z = 40
    assert err.max() < (2e-5 if encoding == "ogl" else 1e-6), err.max()


def test_reconstruction_round_trip_wgsl(renderer):
    """The shipped WGSL decode_view_z/view_pos (wgsl/depth.wgsl, common.wgsl, included
    as every compute shader includes them) give the same positions as the twin."""
    import wgpu

    from hbao_wgpu.gpu.shaders import shader_source

    src = (
        shader_source("common", "sampled")
        + """
@group(1) @binding(0) var<storage, read> depth: array<f32>;
@group(1) @binding(1) var<storage, read_write> out: array<vec4<f32>>;
@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let w = u32(P.width);
    if gid.x >= w || f32(gid.y) >= P.height { return; }
    let i = gid.y * w + gid.x;
    let ndc = pixel_to_ndc(P, vec2<f32>(gid.xy) + 0.5);
    out[i] = vec4<f32>(view_pos(P, ndc.x, ndc.y, decode_view_z(depth[i], P.p22, P.p23)), 0.0);
}
"""
    )
    cam = hb.Camera(fov_y_deg=55, near=0.2, far=80, width=24, height=16)
    rng = np.random.default_rng(2)
    for enc, code in (("ogl", 0), ("linear", 1)):
        d = (rng.uniform(0.5, 0.999, (16, 24)) if enc == "ogl" else rng.uniform(0.3, 70, (16, 24))).astype(np.float32)
        p = gpu_constants(hb.Settings(), Projection.from_camera(cam), 24, 16)
        dev = renderer.device
        mod = dev.create_shader_module(code=src)
        pipe = dev.create_compute_pipeline(
            layout="auto", compute={"module": mod, "entry_point": "main", "constants": {"DEPTH_ENCODING": code}}
        )
        ub = dev.create_buffer_with_data(data=p.tobytes(), usage=wgpu.BufferUsage.UNIFORM)
        db = dev.create_buffer_with_data(data=d, usage=wgpu.BufferUsage.STORAGE)
        ob = dev.create_buffer(size=d.size * 16, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC)
        bg0 = dev.create_bind_group(
            layout=pipe.get_bind_group_layout(0), entries=[{"binding": 0, "resource": {"buffer": ub}}]
        )
        bg = dev.create_bind_group(
            layout=pipe.get_bind_group_layout(1),
            entries=[{"binding": i, "resource": {"buffer": b}} for i, b in enumerate((db, ob))],
        )
        enc_ = dev.create_command_encoder()
        cp = enc_.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg0)
        cp.set_bind_group(1, bg)
        cp.dispatch_workgroups(3, 2)
        cp.end()
        dev.queue.submit([enc_.finish()])
        gpu = np.frombuffer(dev.queue.read_buffer(ob), np.float32).reshape(16, 24, 4)[..., :3]
        g = np.zeros((16, 24, 4), np.float32)
        g[..., 2], g[..., 3] = 1, d
        cpu = twin.reconstruct(g, p, enc)
        # same float32 formula; differences are last-bit rounding (relative 1e-6)
        np.testing.assert_allclose(gpu, cpu, rtol=1e-5, atol=1e-6)
