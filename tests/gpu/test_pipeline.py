"""The core pipeline: packaging, layouts, G-buffer, reconstruction, HBAO and blur
against the NumPy twin, reuse, bad input, CLI."""

from __future__ import annotations

import importlib.resources
import math
import os
import re

import numpy as np
import pytest
import trimesh
from pyglm import glm

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.params import PARAMS_DTYPE, gpu_constants
from hbao_wgpu.validation import twin

from helpers import ON_CI, REPO, TOL, demo, quad, sphere_on_floor
from helpers import twin_inputs as _twin_inputs

# ---------------------------------------------------------------- scenes


def mesh_file_scene(tmp_path):
    """A torus and a box written to a PLY file, loaded back through trimesh."""
    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.35)
    box = trimesh.creation.box(extents=(3, 0.2, 3))
    box.apply_translation((0, -0.45, 0))
    path = tmp_path / "scene.ply"
    trimesh.util.concatenate([torus, box]).export(path)
    return str(path), hb.Camera(eye=(1.5, 2.5, 2.5), target=(0, 0, 0), near=0.2, far=20, width=80, height=72)


def twin_inputs(res, camera, settings):
    return _twin_inputs(camera, settings)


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
    from hbao_wgpu.camera import mat4_bytes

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

    from hbao_wgpu.gpu.shaders import _expand

    src = (
        _expand("common.wgsl", set(), "sampled")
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


# ---------------------------------------------------------------- GPU vs twin

# Tolerances: helpers.TOL (with the reasons for each bound).


@pytest.mark.parametrize("scene", ["demo", "sphere_on_floor", "mesh_file"])
@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
def test_gpu_matches_twin(renderer, compare, tmp_path, scene, estimator):
    mesh, cam = {"demo": demo, "sphere_on_floor": sphere_on_floor, "mesh_file": lambda: mesh_file_scene(tmp_path)}[
        scene
    ]()
    s = hb.Settings(estimator=estimator, radius=0.8, blur="gaussian", blur_passes=2)
    res = renderer.render(mesh, cam, s, intermediates=True)
    assert np.all(np.isfinite(res.gbuffer))
    assert (res.ao < 0.95).mean() > 0.01, "the scene must show some occlusion for the test to mean anything"
    p, noise = twin_inputs(res, cam, s)
    raw = twin.hbao(res.gbuffer, noise, p, s)
    compare(res.raw_ao, raw, *TOL[estimator], what=f"{scene} {estimator} raw AO")
    # The blur pass, on the GPU's own raw AO: only float summation order differs.
    blurred = twin.blur(res.raw_ao, res.gbuffer, p, s)
    compare(res.ao, blurred, *TOL["blur"], what=f"{scene} blur")


# ---------------------------------------------------------------- loop forms

# hbao.wgsl march_hbao's and march_gtao's two loop forms (wgsl/march.wgsl, "Loop
# forms"): STEPS masked samples up to params.UNROLL_STEPS, pairs with a break above.  Each case is rendered
# with the form its steps choose and, through UNROLL_STEPS, with the other one.  Cases:
# the defaults (6 steps); 16 steps; 7 steps with a small radius (many pixels march
# fewer than STEPS samples: n_steps = r_px); 13 steps with a large radius (marches leave
# the image, and an odd count leaves a pair's second sample masked); no snapping; the
# view-z MIP chain (its own load); GTAO at 6 and 16 steps, and over two layers.
LOOP_CASES = {
    "defaults": hb.Settings(blur="none"),
    "steps16": hb.Settings(steps=16, blur="none"),
    "short_marches": hb.Settings(steps=7, radius=0.25, bias_deg=0.0, resolution="full", blur="none"),
    "leaving_the_image": hb.Settings(steps=13, radius=3.0, max_radius_px=200.0, resolution="full", blur="none"),
    "no_snap": hb.Settings(steps=5, snap=False, blur="none"),
    "depth_mips": hb.Settings(steps=6, depth_mips=True, resolution="full", blur="none"),
    "gtao": hb.Settings(estimator="gtao", blur="none"),
    "gtao_steps16": hb.Settings(estimator="gtao", steps=16, blur="none"),
    "gtao_two_layers": hb.Settings(estimator="gtao", layers=2, blur="none"),
}


def _march_shares(res, cam, s):
    """(share of marching pixels with fewer samples than STEPS, share whose radius in
    AO texels reaches past 1.5x their distance to the nearest image edge)."""
    from hbao_wgpu.params import hbao_constants

    p, noise = twin_inputs(res, cam, s)
    s = s.for_size(cam.width, cam.height)
    g = twin.at_ao_resolution(res.gbuffer, s)
    c = hbao_constants(s, noise.shape[0])
    px = twin.marching_pixels(g, twin.linearize_depth(g, p, s.depth_encoding), noise, p, c)
    h, w = g.shape[:2]
    edge = np.minimum.reduce([px.center[:, 0], px.center[:, 1], w - px.center[:, 0], h - px.center[:, 1]])
    return (px.n_steps < s.steps).mean(), (px.step_px * px.n_steps > 1.5 * edge).mean()


@pytest.mark.parametrize("name", LOOP_CASES)
def test_loop_forms_agree(renderer, monkeypatch, name):
    """Both loop forms of the marches give the same raw AO (bit for bit where samples
    snap to texel centres): the same samples in the same order, a masked sample
    counting as background."""
    from hbao_wgpu import params

    s = LOOP_CASES[name]
    cam = hb.demo_camera(72, 56)
    res = renderer.render(hb.demo_scene(), cam, s, intermediates=True)
    assert (res.raw_ao < 0.99).mean() > 0.05, "the case must show occlusion to mean anything"
    short, leaving = _march_shares(res, cam, s)
    if name == "short_marches":
        assert short > 0.3, short
    if name == "leaving_the_image":
        assert leaving > 0.3, leaving
    unrolled = s.steps <= params.UNROLL_STEPS[s.estimator, 2 if s.layers == 2 else 1]
    other_form = dict.fromkeys(params.UNROLL_STEPS, 0 if unrolled else 64)
    monkeypatch.setattr(params, "UNROLL_STEPS", other_form)
    other = renderer.render(hb.demo_scene(), cam, s, intermediates=True)
    if s.snap:
        np.testing.assert_array_equal(other.raw_ao, res.raw_ao)
    else:
        # Unsnapped, the sample point q itself places the sample's ray, and lavapipe's
        # compiler may round q one ulp apart in the unrolled form (measured: 25 of 4032
        # texels, at most 2.4e-7): 1e-6 allows that and no moved sample, which changes
        # an AO value by orders of magnitude more
        np.testing.assert_allclose(other.raw_ao, res.raw_ao, rtol=0, atol=1e-6)


def test_unrolled_form_holds_every_step_count():
    """hbao.wgsl march_horizon's unrolled form keeps its loads in array<Texel, MAX_STEPS>
    (wgsl/march.wgsl): an index past its end would be clamped, a wrong sample without an
    error.  So MAX_STEPS is Settings.steps' upper bound, which test_loop_forms_agree's
    forced unrolled form (UNROLL_STEPS 64) may reach."""
    from hbao_wgpu.gpu import shaders

    found = re.findall(r"const MAX_STEPS: u32 = (\d+)u;", (shaders.shader_dir() / "march.wgsl").read_text())
    assert len(found) == 1, found
    max_steps = int(found[0])
    hb.Settings(steps=max_steps)
    with pytest.raises(ValueError, match="steps"):
        hb.Settings(steps=max_steps + 1)


def test_fma_rounding_is_the_twins(renderer):
    """hbao.wgsl's fma() rounds as twin.fma on this adapter (lavapipe: the product, then
    the sum), or exactly once (a fusing GPU: within TOL of the twin, one rounding per
    fma).  The inputs make the two differ: c is -round(a * b), so the unfused result
    is 0 and the fused one the product's rounding error, nonzero for most pairs."""
    import wgpu

    rng = np.random.default_rng(3)
    a, b = (rng.random(256) + 1).astype(np.float32), (rng.random(256) + 1).astype(np.float32)
    c = -(a * b).astype(np.float32)
    code = """
    @group(0) @binding(0) var<storage, read> v: array<vec4<f32>>;
    @group(0) @binding(1) var<storage, read_write> o: array<f32>;
    @compute @workgroup_size(64)
    fn main(@builtin(global_invocation_id) g: vec3<u32>) { o[g.x] = fma(v[g.x].x, v[g.x].y, v[g.x].z); }
    """
    dev = renderer.device
    src = np.stack([a, b, c, np.zeros_like(a)], -1).astype(np.float32)
    vb = dev.create_buffer_with_data(data=src.tobytes(), usage=wgpu.BufferUsage.STORAGE)
    ob = dev.create_buffer(size=a.nbytes, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC)
    pipe = dev.create_compute_pipeline(
        layout="auto", compute={"module": dev.create_shader_module(code=code), "entry_point": "main"}
    )
    bg = dev.create_bind_group(
        layout=pipe.get_bind_group_layout(0),
        entries=[{"binding": 0, "resource": {"buffer": vb}}, {"binding": 1, "resource": {"buffer": ob}}],
    )
    enc = dev.create_command_encoder()
    cp = enc.begin_compute_pass()
    cp.set_pipeline(pipe)
    cp.set_bind_group(0, bg)
    cp.dispatch_workgroups(4)
    cp.end()
    dev.queue.submit([enc.finish()])
    gpu = np.frombuffer(dev.queue.read_buffer(ob), np.float32)
    fused = (a.astype(np.float64) * b + c).astype(np.float32)  # exact: |a b + c| is one rounding error
    assert np.count_nonzero(fused) > 128  # the inputs do tell the two apart
    if "llvmpipe" in renderer.adapter_info.get("device", "").lower():
        np.testing.assert_array_equal(gpu, twin.fma(a, b, c))
    else:
        assert np.array_equal(gpu, twin.fma(a, b, c)) or np.array_equal(gpu, fused)


@pytest.mark.parametrize("blur", ["gaussian", "gaussian_wide", "bilateral"])
def test_blur_passes_match_twin(renderer, compare, blur):
    mesh, cam = demo()
    s = hb.Settings(blur=blur, blur_passes=3)
    res = renderer.render(mesh, cam, s, intermediates=True)
    p, _ = twin_inputs(res, cam, s)
    compare(res.ao, twin.blur(res.raw_ao, res.gbuffer, p, s), 1e-5, 1e-6, what=blur)
    # every kind is one kernel per axis: k = 3 Gaussian passes are one binomial of 13 taps
    assert res.passes.count(f"{'bilateral_' if blur == 'bilateral' else ''}blur_x") == 1


@pytest.mark.parametrize("size", [(37, 29), (61, 33), (18, 13)])
@pytest.mark.parametrize("kw", [dict(blur="gaussian", blur_passes=2), dict(blur="bilateral", blur_passes=2)])
def test_blocked_blur_matches_the_twin_at_block_edges(renderer, compare, size, kw):
    """wgsl/blur.wgsl blurs BLUR_BLOCK = 4 texels per invocation: at sizes that are no
    multiple of 4 (or of the 32-texel workgroup span) the last run of a row or column
    is short, and its missing lanes must neither be stored nor shift the others.
    Summation order is the one-texel-per-invocation shader's, so TOL["blur"] holds."""
    w, h = size
    mesh, cam = hb.demo_scene(), hb.demo_camera(w, h)
    s = hb.Settings(**kw)
    res = renderer.render(mesh, cam, s, intermediates=True)
    assert (res.raw_ao < 0.99).mean() > 0.05, "the view must show occlusion for the comparison to mean anything"
    p, _ = twin_inputs(res, cam, s)
    compare(res.ao, twin.blur(res.raw_ao, res.gbuffer, p, s), *TOL["blur"], what=f"{kw} {w}x{h}")


@pytest.mark.parametrize("k", [1, 2, 4, 9])
def test_k_gaussian_passes_equal_one_wide_kernel(renderer, k):
    """The 'gaussian' kernel, the binomial of 4k + 1 taps (k passes of the 5-tap kernel,
    variance 1 each, in one), against the sampled Gaussian of sigma sqrt(k)."""
    mesh, cam = demo()
    a = renderer.render(mesh, cam, hb.Settings(blur="gaussian", blur_passes=k)).ao
    b = renderer.render(mesh, cam, hb.Settings(blur="gaussian_wide", blur_passes=k)).ao
    d = np.abs(a - b)
    # The binomial kernel is a Gaussian only approximately (exact variance, lighter
    # tails); at silhouettes the background exclusion renormalises each pass
    # differently.  Measured: mean ~1e-3, max < 0.05; a wrong sigma gives mean > 5e-3.
    assert d.mean() < 2e-3 and d.max() < 0.08, (d.mean(), d.max())


# ---------------------------------------------------------------- behaviour


def test_background_is_one_and_never_darkens(renderer):
    """A single plane facing the camera, background all around: no occlusion anywhere."""
    cam = hb.Camera(eye=(0, 0, 3), target=(0, 0, 0), width=48, height=48)
    plane = quad(0.0, half=0.6)
    s = hb.Settings(bias_deg=0.0, blur="none")
    res = renderer.render(plane, cam, s, intermediates=True)
    bg = np.sum(res.gbuffer[..., :3] ** 2, -1) < 0.25
    assert bg.any() and (~bg).any()
    assert np.all(res.ao[bg] == 1.0)
    # exact-plane samples differ from the tangent by float rounding only
    assert res.ao.min() > 0.999, res.ao.min()


def test_radius_below_one_pixel_early_out(renderer):
    mesh, cam = demo()
    res = renderer.render(mesh, cam, hb.Settings(radius=1e-4, blur="none"))
    assert np.all(res.ao == 1.0)


def test_second_call_reuses_pipelines_and_textures(renderer):
    mesh, cam = demo()
    renderer.render(mesh, cam)
    builds, targets = renderer.pipeline_builds, dict(renderer.resources.targets.items())
    renderer.render(mesh, cam)
    renderer.render(mesh, cam.with_size(cam.width, cam.height))
    assert renderer.pipeline_builds == builds
    assert dict(renderer.resources.targets.items()) == targets


def test_ao_from_own_gbuffer_matches_render(renderer):
    mesh, cam = demo()
    s = hb.Settings()
    res = renderer.render(mesh, cam, s, intermediates=True)
    other = hb.ao_from_gbuffer(res.gbuffer[..., :3], res.gbuffer[..., 3], np.array(cam.proj_gl()), s)
    np.testing.assert_array_equal(other.ao, res.ao)


@pytest.mark.parametrize("ortho", [False, True])
@pytest.mark.parametrize("encoding", ["ogl", "linear"])
def test_gbuffer_pass_writes_the_view_z_of_its_stored_depth(renderer, encoding, ortho):
    """The G-buffer pass's second target holds exactly what the depth linearisation
    (twin.linearize_depth, the own-G-buffer path's pass) makes of the stored depth:
    the same decode, bit for bit, and 0 on background."""
    from hbao_wgpu.gpu.renderer import _read_array, readback

    mesh = hb.demo_scene()
    cam = hb.Camera.orthographic(half_height=2.0, eye=(2, 2.5, 3.5), width=40, height=24) if ortho else demo(40, 24)[1]
    s = hb.Settings(depth_encoding=encoding)
    res = renderer.render(mesh, cam, s, intermediates=True)
    t = renderer.resources.targets_for(40, 24, 1)
    enc = renderer.device.create_command_encoder()
    r = readback(enc, renderer.resources, t.view_z, 4, 1, renderer.max_readback_bytes)
    renderer.device.queue.submit([enc.finish()])
    z = _read_array(r)
    p = gpu_constants(s, Projection.from_camera(cam), 40, 24)
    want = twin.linearize_depth(res.gbuffer, p, encoding)
    assert 0.2 < (want != 0).mean() < 1.0, "the view must hold surface and background"
    np.testing.assert_array_equal(z.view(np.uint32), want.view(np.uint32))


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "glb"])
def test_mesh_formats_load(renderer, tmp_path, ext):
    box = trimesh.creation.box(extents=(1, 1, 1))
    path = tmp_path / f"box.{ext}"
    box.export(path)
    soup = hb.to_soup(str(path))
    assert len(soup.faces) == 12
    res = renderer.render(str(path), hb.Camera(eye=(2, 2, 2), width=16, height=16))
    assert res.ao.shape == (16, 16)


def test_scene_transforms_are_applied():
    sc = trimesh.Scene()
    sc.add_geometry(
        trimesh.creation.box(extents=(1, 1, 1)), transform=trimesh.transformations.translation_matrix((5, 0, 0))
    )
    sc.add_geometry(trimesh.creation.box(extents=(1, 1, 1)))
    b = hb.to_soup(sc).bounds
    np.testing.assert_allclose(b, [[-0.5, -0.5, -0.5], [5.5, 0.5, 0.5]])


# ---------------------------------------------------------------- bad input


def _bad_meshes():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    nan = v.copy()
    nan[1, 0] = np.nan
    inf = v.copy()
    inf[2, 2] = np.inf
    return {
        "nan": trimesh.Trimesh(nan, [[0, 1, 2]], process=False),
        "inf": trimesh.Trimesh(inf, [[0, 1, 2]], process=False),
        "empty": trimesh.Trimesh(),
        "empty_list": [],
        "empty_scene": trimesh.Scene(),
        "missing_file": "/nonexistent/mesh.obj",
        "not_a_mesh": 42,
    }


BAD_MESH_MESSAGES = {
    "nan": "NaN or Inf",
    "inf": "NaN or Inf",
    "empty": "empty",
    "empty_list": "empty list",
    "empty_scene": "no triangle meshes",
    "missing_file": "not found",
    "not_a_mesh": "cannot use int as a mesh",
}


@pytest.mark.parametrize("name", list(_bad_meshes()))
def test_bad_mesh_raises_before_gpu_work(renderer, monkeypatch, name):
    # Any texture or submission for this render would mean GPU work began.
    res = renderer.resources
    monkeypatch.setattr(res, "targets_for", lambda *a: pytest.fail("textures touched before validation"))
    monkeypatch.setattr(renderer, "_run", lambda *a, **k: pytest.fail("work encoded before validation"))
    with pytest.raises(ValueError, match=BAD_MESH_MESSAGES[name]):
        renderer.render(_bad_meshes()[name], hb.Camera(width=8, height=8))


def test_size_beyond_device_limit(renderer):
    side = renderer.max_side + 1
    if side > 16384:
        cam = hb.Camera(width=16384, height=16)
        renderer.max_side, old = 8192, renderer.max_side  # pretend a smaller device
        try:
            with pytest.raises(ValueError, match="max-texture-dimension-2d"):
                renderer.render(trimesh.creation.box(), cam)
        finally:
            renderer.max_side = old
    else:
        with pytest.raises(ValueError, match="max-texture-dimension-2d"):
            renderer.render(trimesh.creation.box(), hb.Camera(width=side, height=16))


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
