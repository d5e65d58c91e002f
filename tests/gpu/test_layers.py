"""Settings.layers = 2: the depth-peeled second layer (wgsl/gbuffer_peel.wgsl) and the
two-layer march (wgsl/hbao.wgsl LAYERS), against the NumPy twin; with one layer no
second pass runs and no second texture exists."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import wgpu

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.noise import noise_texture
from hbao_wgpu.params import (
    LAYER_PROBE_SHARE,
    LAYER_PROBE_STRIDE,
    gpu_constants,
    layer_separation,
    resolution_factor,
)
from hbao_wgpu.validation import closed_form as cf
from hbao_wgpu.validation import scenes, twin

from helpers import TOL, demo, read_texture, sphere_on_floor, twin_inputs, upload_texture

STORE = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC


def _inputs(cam, s):
    return gpu_constants(s, Projection.from_camera(cam), cam.width, cam.height), noise_texture(
        s.noise, 64, s.noise_seed
    )


def _peel_tol(z1):
    """Allowed slack of the peel invariant, view units: the shader compares the exact
    fragment z with layer 1's z decoded from the 'ogl' depth (float32: relative error
    about 1e-6 |z| near, growing as z^2 / near far away); 1e-4 |z| covers both scenes'
    depth ranges and is 1000x smaller than any layer_separation tested here."""
    return 1e-4 * np.abs(z1)


@pytest.mark.parametrize("resolution", ["full", "half"])
@pytest.mark.parametrize("scene", ["demo", "sphere_on_floor"])
def test_layer_two_is_background_or_behind_layer_one(renderer, scene, resolution):
    """Below full resolution the peel's texels are the AO resolution's (AOResult.gbuffer2),
    compared with layer 1's texel f*i, as the shader compares them."""
    mesh, cam = {"demo": demo, "sphere_on_floor": sphere_on_floor}[scene]()
    s = hb.Settings(layers=2, radius=0.8, resolution=resolution)
    res = renderer.render(mesh, cam, s, intermediates=True)
    p, _ = _inputs(cam, s)
    z1 = twin.linearize_depth(twin.at_ao_resolution(res.gbuffer, s), p, s.depth_encoding)
    assert res.gbuffer2.shape[:2] == z1.shape == res.raw_ao.shape
    z2 = twin.linearize_depth(res.gbuffer2, p, s.depth_encoding)
    bad = twin.peel_violations(z1, z2, layer_separation(s), _peel_tol(z1))
    assert not bad.any(), f"{bad.sum()} layer-2 texels closer than {layer_separation(s)} behind layer 1"
    # the test means something only where layer 2 holds surfaces (the floor under the sphere, back faces)
    assert (z2 != 0).mean() > 0.05, (z2 != 0).mean()
    assert ((z2 != 0) & (z2 > z1 - 2 * layer_separation(s))).any(), "no texel near the separation was tested"


def _sloped_layers():
    """A floor, an open panel tilted above it and a closed box, seen obliquely (view z
    changes along both image axes), 94 x 78 pixels: layer 2 holds the floor under the
    panel (front faces) and the box's far side (back faces).  Halved, the AO texels'
    sample points lie off their own centres by a quarter texel; quartered, the sides are
    not multiples of 4 (the last block is cut) and the offset is another.  (A side not
    divisible by 2 would put the halved sample points at the AO texel centres
    themselves: raster_camera.ao_resolution_clip's offset is 0 there, and a wrong 0 would pass.)"""
    floor = trimesh.creation.box(extents=(8, 0.1, 8)).apply_translation((0, -0.05, 0))
    panel = trimesh.Trimesh(
        [[-3, 0.8, -2.5], [0.6, 1.0, -2.5], [0.6, 1.6, 1.5], [-3, 1.4, 1.5]], [[0, 1, 2], [0, 2, 3]], process=False
    )
    box = trimesh.creation.box(extents=(1.4, 1.4, 1.4)).apply_translation((1.4, 0.7, 0.2))
    cam = hb.Camera(eye=(2.5, 4.5, 4), target=(0, 0.5, 0), near=0.5, far=30, width=94, height=78)
    return trimesh.util.concatenate([floor, panel, box]), cam


def _smooth_at(z: np.ndarray, f: int, shape: tuple) -> np.ndarray:
    """(shape) bool: AO texels i whose full-resolution texel f*i and its 8 neighbours (those
    inside the image) all hold layer 2, of one facing, within 20 per cent of the centre's
    view z: no edge of another surface passes within a pixel of the sample point."""
    h, w = z.shape
    c = z[::f, ::f][: shape[0], : shape[1]]
    ok = c != 0
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            iy = np.clip(np.arange(shape[0]) * f + dy, 0, h - 1)
            ix = np.clip(np.arange(shape[1]) * f + dx, 0, w - 1)
            n = z[np.ix_(iy, ix)]
            ok &= (n != 0) & (np.sign(n) == np.sign(c)) & (np.abs(n - c) <= 0.2 * np.abs(c))
    return ok


@pytest.mark.parametrize(
    "resolution, guard", [("half", 0.0), ("quarter", 0.0), ("half", 0.5)], ids=["half", "quarter", "half-guard"]
)
def test_low_resolution_peel_samples_layer_one_texels(renderer, resolution, guard):
    """The peel at the AO resolution (raster_camera.ao_resolution_clip) samples each texel i at the
    centre of full-resolution pixel f*i: its layer 2 is the full-resolution peel's texel f*i
    up to rounding, away from edges, on an image whose sides f does not divide (the last
    AO texel's block is cut) and under a guard band (the padded image's sides).  The floor
    and the box's back faces slope in view z along both axes, so a sample point half an AO
    texel off (a full pixel at half resolution) would change z by far more than the
    tolerance: checked below on the full-resolution neighbour f*i + (1, 1)."""
    mesh, cam = _sloped_layers()
    s = hb.Settings(layers=2, radius=0.8, resolution=resolution, guard_band=guard)
    low = renderer.render(mesh, cam, s, intermediates=True)
    full = renderer.render(mesh, cam, s.replace(resolution="full"), intermediates=True)
    f = resolution_factor(s)
    assert "downsample_2" not in low.passes and low.gbuffer2.shape[:2] == low.raw_ao.shape == (-(-78 // f), -(-94 // f))
    assert (low.guard_px > 0) == (guard > 0)
    p_low, _ = twin_inputs(cam, s)
    p_full, _ = twin_inputs(cam, s.replace(resolution="full"))
    z_low = twin.linearize_depth(low.gbuffer2, p_low, s.depth_encoding, layer=2)
    z_full = twin.linearize_depth(full.gbuffer2, p_full, s.depth_encoding, layer=2)
    z_fixed = z_full[::f, ::f]  # the old path: the full-resolution peel through downsample.wgsl's texel
    smooth = _smooth_at(z_full, f, z_low.shape)
    assert smooth.sum() > 30 and (z_low[smooth] > 0).any() and (z_low[smooth] < 0).any()  # back faces and floor
    # rounding: the same surface interpolated at the same point from a projection rounded
    # apart in float32 (the AO-resolution map folded into proj_zo): a few ulp of z
    tol = 1e-5 * np.abs(z_fixed)
    bad = smooth & ~(np.abs(z_low - z_fixed) <= tol)
    assert not bad.any(), f"{bad.sum()} smooth texels off, worst {np.abs(z_low - z_fixed)[smooth].max()}"
    # everywhere else only rasterisation ties (a sample point on a triangle edge) may differ
    differ = (z_low != 0) != (z_fixed != 0)
    assert differ.sum() <= 0.01 * (z_fixed != 0).sum(), differ.sum()
    # the test's teeth: one full-resolution pixel down and right (half an AO texel at half
    # resolution) is far off on nearly every smooth texel (measured: 90 per cent of them
    # beyond 37 tol, half beyond 1900 tol)
    shifted = z_full[1::f, 1::f]
    h, w = shifted.shape
    off = np.abs(shifted - z_fixed[:h, :w]) > 10 * tol[:h, :w]
    assert off[smooth[:h, :w]].mean() > 0.8, off[smooth[:h, :w]].mean()


def test_peel_violations_finds_a_texel_too_close():
    z1 = np.array([[-1.0, -1.0, 0.0]], np.float32)
    z2 = np.array([[-1.6, -1.2, -3.0]], np.float32)  # ok; only 0.2 behind; behind background
    np.testing.assert_array_equal(twin.peel_violations(z1, z2, 0.5), [[False, True, True]])


@pytest.mark.parametrize("scene", ["demo", "sphere_on_floor"])
@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
def test_two_layer_march_matches_twin(renderer, compare, scene, estimator):
    mesh, cam = {"demo": demo, "sphere_on_floor": sphere_on_floor}[scene]()
    s = hb.Settings(estimator=estimator, radius=0.8, layers=2)
    res = renderer.render(mesh, cam, s, intermediates=True)
    p, noise = _inputs(cam, s)
    raw = twin.hbao(res.gbuffer, noise, p, s, res.gbuffer2)
    compare(res.raw_ao, raw, *TOL["gtao2" if estimator == "gtao" else "hbao"], what=f"{scene} {estimator} two layers")
    # layer 2 must change something, else the comparison would not test it
    one = twin.hbao(res.gbuffer, noise, p, s.replace(layers=1))
    assert np.abs(one - raw).max() > 0.05


@pytest.mark.parametrize("resolution", ["half", "quarter"])
@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
def test_two_layer_march_matches_twin_below_full_resolution(renderer, compare, resolution, estimator):
    """Below full resolution layer 2 is peeled at the AO resolution, at the centres of
    layer 1's source texels (so an AO texel's two view z are one source pixel's two
    layers: test_low_resolution_peel_samples_layer_one_texels), after layer 1's
    downsample and with nothing of its own to downsample; the march takes both, and the
    upsample is guided by layer 1 as with one layer."""
    mesh, cam = sphere_on_floor()
    s = hb.Settings(estimator=estimator, radius=0.8, layers=2, resolution=resolution)
    res = renderer.render(mesh, cam, s, intermediates=True)
    assert res.passes[:3] == ["gbuffer", "downsample", "gbuffer_peel"] and "downsample_2" not in res.passes
    assert res.gbuffer2.shape[:2] == res.raw_ao.shape
    p, noise = twin_inputs(cam, s)
    raw = twin.hbao(res.gbuffer, noise, p, s, res.gbuffer2)
    compare(
        res.raw_ao, raw, *TOL["gtao2" if estimator == "gtao" else "hbao"], what=f"{resolution} {estimator} two layers"
    )
    one = twin.hbao(res.gbuffer, noise, p, s.replace(layers=1))
    assert np.abs(one - raw).max() > 0.05  # layer 2 changes the low-resolution march
    # blur and upsample of the GPU's raw AO, guided by layer 1 alone as with one layer
    want = twin.upsample(twin.blur(res.raw_ao, res.gbuffer, p, s), res.gbuffer, p, s)
    compare(res.ao, want, *TOL["blur"], what=f"{resolution} two layers, blurred + upsampled")


def test_one_layer_has_no_second_pass_or_texture(adapter):
    r = hb.Renderer()
    mesh, cam = demo(32)
    res = r.render(mesh, cam, hb.Settings(), intermediates=True)
    assert "gbuffer_peel" not in res.passes
    assert res.gbuffer2 is None
    assert not any(t.has_layer2 for _, t in r.resources.targets.items())
    assert all(key[0] != "gbuffer_peel" and "LAYERS" not in dict(key[1]) for key in r.compiled)
    res2 = r.render(mesh, cam, hb.Settings(layers=2), intermediates=True)
    assert res2.passes[:2] == ["gbuffer", "gbuffer_peel"]  # each G-buffer pass writes its own view z
    assert any(key[0] == "gbuffer_peel" for key in r.compiled)
    assert any(dict(key[1]).get("LAYERS") == 2 for key in r.compiled if key[0] == "hbao")


def test_two_layers_need_a_second_layer(renderer):
    """Without a mesh to peel, layers=2 needs depth2, on both input paths, before any GPU work."""
    mesh, cam = demo(32)
    g = renderer.render(mesh, cam, intermediates=True).gbuffer
    with pytest.raises(ValueError, match="needs a second depth layer: pass depth2="):
        hb.ao_from_gbuffer(g[..., :3], g[..., 3], cam, hb.Settings(layers=2))
    depth = upload_texture(renderer.device, g[..., 3], "r32float")
    out = renderer.device.create_texture(size=(32, 32, 1), format="r32float", usage=STORE)
    with pytest.raises(ValueError, match="pass depth2="):
        renderer.encode_ao(None, depth, cam, out, settings=hb.Settings(layers=2), depth_kind="linear")
    with pytest.raises(ValueError, match="layers"):
        hb.Settings(layers=3)


def _peeled(renderer, enc: str, resolution: str = "full", scene=None, radius: float = 0.8):
    """The sphere on the floor (or `scene`, (mesh, camera)) rendered with two layers:
    (result, camera, settings, depth2) with depth2 layer 2's depth as ao_from_gbuffer
    takes it (background: the clear value)."""
    mesh, cam = scene or sphere_on_floor()
    s = hb.Settings(layers=2, radius=radius, depth_encoding=enc, resolution=resolution)
    res = renderer.render(mesh, cam, s, intermediates=True)
    clear = np.float32(1.0 if enc == "ogl" else 0.0)
    bg2 = np.sum(res.gbuffer2[..., :3] ** 2, -1) < 0.25
    low = np.where(bg2, clear, res.gbuffer2[..., 3])
    # below full resolution the peel's layer 2 is the AO resolution's: texel i is the surface
    # at full-resolution pixel f*i, where a given layer 2 is downsampled from; elsewhere empty
    f = resolution_factor(s.for_size(cam.width, cam.height))
    depth2 = np.full((cam.height, cam.width), clear, np.float32)
    depth2[::f, ::f] = low
    return res, cam, s, depth2


def _unknown_facing(scene):
    """The scene with every other triangle wound the other way: the same pictures, but no
    facing the peel can trust (hbao_wgpu/facing.py gives every vertex 0)."""
    mesh, cam = scene
    f = mesh.faces.copy()
    f[::2] = f[::2, ::-1]
    return trimesh.Trimesh(mesh.vertices, f, process=False), cam


@pytest.mark.parametrize("enc, resolution", [("ogl", "full"), ("linear", "full"), ("linear", "half")])
def test_given_second_layer_goes_through_bit_for_bit(renderer, enc, resolution):
    """ao_from_gbuffer with the peel's own two layers is the mesh render's AO bit for bit:
    the same view z of both layers reach the same passes (layer-2 normals are not read).
    A given layer 2 carries no facing, so the mesh's must be unknown too (with it the
    sector march ends the sphere at its back face: test_peel_marks_the_back_of_a_closed_box)."""
    res, cam, s, depth2 = _peeled(renderer, enc, resolution, _unknown_facing(sphere_on_floor()))
    g = res.gbuffer
    got = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, s, intermediates=True, depth2=depth2)
    assert got.passes[:2] == ["linearize_depth", "linearize_depth_2"]
    one = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, s.replace(layers=1)).ao
    assert np.abs(one - res.ao).max() > 0.05  # layer 2 matters here
    np.testing.assert_array_equal(got.ao, res.ao)


def test_given_second_layer_is_checked_before_gpu_work(renderer, monkeypatch):
    res, cam, s, depth2 = _peeled(renderer, "linear")
    g = res.gbuffer
    monkeypatch.setattr(renderer, "_run", lambda *a, **k: pytest.fail("GPU work before the check"))
    run = lambda d2, settings=s: renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, settings, depth2=d2)
    with pytest.raises(ValueError, match="shape of depth"):
        run(depth2[:-1])
    has2 = np.argwhere(depth2 > 0)
    i, j = has2[len(has2) // 2]
    sep = layer_separation(s)
    for value in (g[i, j, 3] * 0.9, g[i, j, 3] + 0.9 * sep):  # in front of layer 1; behind, but too close
        d2 = depth2.copy()
        d2[i, j] = value
        with pytest.raises(ValueError, match=rf"at least layer_separation .* 1 pixels \(first: row {i}, column {j}\)"):
            run(d2)
    bg1 = np.sum(g[..., :3] ** 2, -1) == 0
    d2 = depth2.copy()
    d2[bg1] = 50.0
    with pytest.raises(ValueError, match=f"where layer 1 is background; {bg1.sum()} pixels"):
        run(d2)
    with pytest.raises(ValueError, match="pass depth2="):
        run(None)
    with pytest.raises(ValueError, match="settings.layers=1"):
        run(depth2, s.replace(layers=1))
    with pytest.raises(pytest.fail.Exception, match="GPU work"):
        run(depth2)  # the peel's own layer 2 passes every check and reaches the GPU


@pytest.mark.parametrize("resolution", ["full", "half"])
def test_texture_second_layer_is_the_array_input_bit_for_bit(renderer, resolution):
    """encode_ao with depth2: 'linear' r32float textures decode as the NumPy upload does
    (z = -d), so the AO is ao_from_gbuffer's (and the mesh render's) bit for bit.  A
    depth2 equal to depth lies 0 behind layer 1, less than the separation: the import
    drops every texel (import_depth.wgsl LAYER2) and the AO is that of an empty layer 2."""
    res, cam, s, depth2 = _peeled(renderer, "linear", resolution, _unknown_facing(sphere_on_floor()))
    d, g = renderer.device, res.gbuffer
    rgba = np.concatenate([g[..., :3], np.zeros(g.shape[:2] + (1,), np.float32)], -1)
    normals, depth = upload_texture(d, rgba, "rgba32float"), upload_texture(d, g[..., 3], "r32float")

    def encode(d2):
        out = d.create_texture(size=(cam.width, cam.height, 1), format="r32float", usage=STORE)
        kw = dict(normals=normals, settings=s, depth_kind="linear", depth2=upload_texture(d, d2, "r32float"))
        return renderer.encode_ao(None, depth, cam, out, **kw), read_texture(d, out)

    passes, ao = encode(depth2)
    assert passes[:2] == ["import_depth", "import_depth_2"]
    np.testing.assert_array_equal(ao, res.ao)
    one = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, s.replace(layers=1)).ao
    assert np.abs(one - ao).max() > 0.05  # layer 2 matters here
    np.testing.assert_array_equal(encode(g[..., 3])[1], encode(np.zeros_like(depth2))[1])


def _auto_scenes(size: int = 64) -> dict:
    """name -> (mesh, camera, radius, the layers 'auto' must pick): where two layers pay
    (the measured errors against trace_ao are in params.py beside LAYER_PROBE_SHARE) and
    where layer 2 changes no horizon."""
    out = {
        k: v + ({"city": 2, "corner": 1}[k],)
        for k, v in scenes.accuracy_scenes(size).items()
        if k in ("city", "corner")
    }
    sc = cf.sphere_on_floor(size=size)
    out["sphere_above"] = (sc.mesh, hb.Camera.orbit((0.0, 0.6, 0.0), 6.0, 30.0, 80.0, width=size, height=size), 1.0, 2)
    plane_cam = hb.Camera.orbit((0, 0, 0), 6.0, 30.0, 40.0, width=size, height=size)
    out["plane"] = (trimesh.creation.box((8, 0.1, 8)), plane_cam, 1.0, 1)
    sphere_cam = hb.Camera.orbit((0, 0, 0), 4.0, 30.0, 30.0, width=size, height=size)
    out["convex"] = (trimesh.creation.icosphere(3, 1.0), sphere_cam, 1.0, 1)
    return out


AUTO = _auto_scenes()


@pytest.mark.parametrize("resolution", ["full", "half"])
@pytest.mark.parametrize("name", list(AUTO))
def test_auto_picks_two_layers_where_they_pay_and_one_where_not(renderer, name, resolution):
    """layers='auto' peels, probes and marches what it chose: the AO is that layer count's
    bit for bit (with 1: no second texture reaches the HBAO pass, so it is layers=1's AO),
    the choice is recorded, and the GPU's share is the twin's (wgsl/layer_probe.wgsl)."""
    mesh, cam, radius, want = AUTO[name]
    s = hb.Settings(radius=radius, resolution=resolution)
    got = renderer.render(mesh, cam, s.replace(layers="auto"), intermediates=True)
    forced = renderer.render(mesh, cam, s.replace(layers=want), intermediates=True)
    assert got.layers == want, (name, got.layer_share)
    assert "layer_probe" in got.passes and (got.gbuffer2 is None) == (want == 1)
    np.testing.assert_array_equal(got.ao, forced.ao)
    two = forced if want == 2 else renderer.render(mesh, cam, s.replace(layers=2), intermediates=True)
    p, noise = twin_inputs(cam, s)
    # counts of texels: GPU and twin agree to the bit here; one texel's horizon test flipping
    # on a last-bit difference would move the share by one texel
    z = twin.linearize_depth(twin.at_ao_resolution(two.gbuffer, s), p, s.depth_encoding)
    n = (z[::LAYER_PROBE_STRIDE, ::LAYER_PROBE_STRIDE] != 0).sum()  # the texels probed
    assert abs(got.layer_share - twin.layer_share(two.gbuffer, two.gbuffer2, noise, p, s)) <= 1.0 / n
    assert (got.layer_share >= LAYER_PROBE_SHARE) == (want == 2)


def test_auto_without_a_second_layer_and_on_textures(renderer):
    """ao_from_gbuffer: 'auto' with depth2 probes it, without marches one layer (nothing to
    probe); encode_ao marches one layer without depth2 (so a preset's 'auto' works there),
    and cannot read back mid-recording to probe a given depth2."""
    res, cam, s, depth2 = _peeled(renderer, "linear", scene=_unknown_facing(AUTO["city"][:2]), radius=AUTO["city"][2])
    g, auto = res.gbuffer, s.replace(layers="auto")
    with_two = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, auto, depth2=depth2)
    assert with_two.layers == 2 and with_two.layer_share >= LAYER_PROBE_SHARE
    np.testing.assert_array_equal(with_two.ao, res.ao)
    alone = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, auto)
    assert alone.layers == 1 and alone.layer_share is None and "layer_probe" not in alone.passes
    depth = upload_texture(renderer.device, g[..., 3], "r32float")
    out = renderer.device.create_texture(size=(cam.width, cam.height, 1), format="r32float", usage=STORE)
    one = renderer.device.create_texture(size=(cam.width, cam.height, 1), format="r32float", usage=STORE)
    renderer.encode_ao(None, depth, cam, one, settings=s.replace(layers=1), depth_kind="linear")
    assert renderer.encode_ao(None, depth, cam, out, settings=auto, depth_kind="linear")  # one layer
    np.testing.assert_array_equal(read_texture(renderer.device, out), read_texture(renderer.device, one))
    d2 = upload_texture(renderer.device, depth2, "r32float")
    with pytest.raises(ValueError, match="cannot run the layer probe"):
        renderer.encode_ao(None, depth, cam, out, settings=auto, depth_kind="linear", depth2=d2)


def test_pass_times_add_up_with_two_layers(renderer):
    """Pass times run from the end of the pass before to the pass's own end, so they add
    up to the frame's GPU time.  With each pass's own begin/end pair, lavapipe's lazily
    recorded beginning-of-pass timestamps hid the HBAO pass of a half-resolution
    two-layer frame in the gap before it: the two-layer frame summed to 0.4x the
    one-layer frame's time, though it does strictly more work (a second G-buffer pass,
    twice the loads)."""
    from hbao_wgpu.gpu.renderer import pass_times_ms

    q = np.array([100, 150, 900, 1200, 1250, 4250], np.float64) * 1e6  # begin/end pairs, ns
    assert pass_times_ms(q, ["a", "b", "c"]) == {"a": 50.0, "b": 1050.0, "c": 3050.0}
    if not renderer.has_timestamps:
        pytest.skip("adapter without timestamp queries")
    mesh, cam, R = scenes.accuracy_scenes(192)["city"]
    total = {1: [], 2: []}
    for _ in range(5):  # interleaved, medians: the machine's load moves both alike
        for layers in (1, 2):
            t = renderer.render(mesh, cam, hb.Settings.preset("high", radius=R, layers=layers)).times_ms
            total[layers].append(sum(t.values()))
    assert set(t) == {"gbuffer", "gbuffer_peel", "downsample", "layer_pair", "hbao", "upsample"}  # high: no blur
    # measured 1.3-1.6x; 0.9 leaves room for load noise and still fails the old 0.4x
    assert np.median(total[2]) > 0.9 * np.median(total[1]), total


def _quad(z, flip=False):
    f = [[0, 1, 2], [0, 2, 3]] if not flip else [[0, 2, 1], [0, 3, 2]]
    return trimesh.Trimesh([[-2, -2, z], [2, -2, z], [2, 2, z], [-2, 2, z]], f, process=False)


def _box(flip_one=False, inward=False):
    b = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    if inward:
        b.invert()
    if flip_one:
        f = b.faces.copy()
        f[0] = f[0][::-1]
        b = trimesh.Trimesh(b.vertices, f, process=False)
    return b


FACING_CAM = hb.Camera(eye=(1.2, 1.0, 3.0), target=(0.0, 0.0, 0.0), near=0.5, far=20, width=48, height=48)


def _layer2_z(renderer, mesh):
    """Layer 2's view z as the march reads it (twin.linearize_depth, LAYER = 2: > 0 a
    back face, < 0 a front face, 0 nothing), after checking the GPU's own layer-2 z."""
    s = hb.Settings(layers=2, radius=1.0)  # separation 0.5: the unit box's back faces are kept
    res = renderer.render(mesh, FACING_CAM, s, intermediates=True)
    p, _ = _inputs(FACING_CAM, s)
    z2 = twin.linearize_depth(res.gbuffer2, p, s.depth_encoding, layer=2)
    assert (z2 != 0).sum() > 100, "the view must hold layer-2 texels to test"
    return z2


@pytest.mark.parametrize("inward", [False, True])
def test_peel_marks_the_back_of_a_closed_box(renderer, inward):
    # outward or consistently inward winding: either way the far side is its back face
    # (hbao_wgpu/facing.py gives -1 to the inward box, which reverses front_facing)
    z2 = _layer2_z(renderer, _box(inward=inward))
    assert (z2[z2 != 0] > 0).all(), f"{(z2 < 0).sum()} layer-2 texels of the box taken as front faces"


@pytest.mark.parametrize("flip", [False, True])
def test_peel_marks_separate_planes_front_facing(renderer, flip):
    # two open planes, the far one wound either way: it is the next object, never a back face
    z2 = _layer2_z(renderer, trimesh.util.concatenate([_quad(0.0), _quad(-1.0, flip)]))
    assert (z2[z2 != 0] < 0).all(), f"{(z2 > 0).sum()} texels of an open plane taken as back faces"


def test_inconsistent_winding_falls_back_to_front_faces(renderer):
    # one flipped triangle: the winding means nothing, so layer 2 counts as the next
    # object and layer 1 gets the bounded thickness, as for open surfaces
    z2 = _layer2_z(renderer, _box(flip_one=True))
    assert (z2[z2 != 0] < 0).all(), f"{(z2 > 0).sum()} texels taken as back faces despite the bad winding"


def test_sector_march_matches_twin_on_the_thin_panel_and_the_box(renderer, compare):
    # every kind of layer-2 texel the sector march tells apart: back faces (the box),
    # front faces behind a thin object (the panel before the wall) and none
    mesh = trimesh.util.concatenate([_quad(-1.5), _quad(-0.9), _box().apply_translation((1.5, 0.5, -0.2))])
    s = hb.Settings(radius=1.0, layers=2, directions=8, steps=8)
    res = renderer.render(mesh, FACING_CAM, s, intermediates=True)
    p, noise = _inputs(FACING_CAM, s)
    z2 = twin.linearize_depth(res.gbuffer2, p, s.depth_encoding, layer=2)
    assert (z2 > 0).sum() > 20 and (z2 < 0).sum() > 20, "both kinds of layer 2 must be in view"
    compare(res.raw_ao, twin.hbao(res.gbuffer, noise, p, s, res.gbuffer2), *TOL["hbao"], what="sectors")


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
def test_layer_one_is_at_least_step_layer_steps_deep(renderer, compare, monkeypatch, estimator):
    """params.STEP_LAYER: where layer 2 is not its back face, layer 1's object reaches at
    least that many march steps behind its point (hbao_sectors.wgsl layer1_depth).  With 3
    steps over R that is 4/3 R, beyond LONE_LAYER's 0.3 R, so it closes more of each
    direction than the constant alone, and the GPU follows the twin with it and without."""
    from hbao_wgpu import params

    mesh, cam = sphere_on_floor()
    s = hb.Settings(estimator=estimator, radius=0.8, layers=2, steps=3, directions=8)
    p, noise = _inputs(cam, s)
    shipped = params.STEP_LAYER
    assert shipped >= 1.0
    got = {}
    for k in (shipped, 0.0):
        monkeypatch.setattr(params, "STEP_LAYER", k)
        res = renderer.render(mesh, cam, s, intermediates=True)
        raw = twin.hbao(res.gbuffer, noise, p, s, res.gbuffer2)
        compare(res.raw_ao, raw, *TOL["gtao2" if estimator == "gtao" else "hbao"], what=f"{estimator} STEP_LAYER {k}")
        got[k] = res.raw_ao
    hit = np.isfinite(got[0.0]) & (got[0.0] < 1.0)
    # deeper segments only add occlusion: never more open, and darker somewhere
    assert (got[shipped][hit] <= got[0.0][hit] + 2e-3).all()  # 2e-3: bin flips at segment ends
    assert (got[0.0] - got[shipped])[hit].max() > 0.05


def test_sector_bins_reach_both_ends_of_the_mask():
    # the shader builds bins [lo, hi) from two shifts that are defined only for hi > lo
    # (hbao.wgsl segment_bins): the twin, which the GPU matches (the tests above), must
    # give all 32 bins for a segment from the zenith down to the tangent plane, none for
    # an empty one or one inside a single bin, and the bins between for the rest
    f32 = np.float32
    n = 4
    ctx = twin._Ctx(None, {"inv_r2": f32(1e-4)}, {"ATTENUATION": True})
    # the point (0.01, 0, 10 - t), t behind: sine ~1 at t = 0, 0 at t = 10; R = 100
    ln = twin._Line(
        dz=np.full(n, 10, f32), a=np.ones(n, f32), hb2=np.full(n, -20, f32), dist2=np.full(n, 100.0001, f32),
        tn=np.full(n, 10, f32), half=np.full(n, 100, f32), off=np.full(n, 0.5, f32),
    )  # fmt: skip
    start = np.array([0, 0, 0, 10 - 0.01 / np.sqrt(3)], f32)  # the last: sine 0.5 (bin edge 16)
    end = np.array([10, 0, 1e-4, 10], f32)
    bits, w = twin.segment_bins(ctx, ln, start, end, f32(32), np.ones(n, bool))
    assert [hex(b) for b in bits] == ["0xffffffff", "0x0", "0x0", "0xffff"]
    assert np.allclose(w[[0, 3]], 1)  # the segment's nearest point is the pixel's neighbour
