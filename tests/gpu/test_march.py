"""The HBAO pass against the NumPy twin (both estimators, three scenes) and the march's loop
forms and rounding, which must give the twin's samples in the twin's order."""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.validation import twin

from helpers import TOL, demo, sphere_on_floor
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
