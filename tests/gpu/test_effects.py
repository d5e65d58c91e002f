"""Issue 5: effects compiled in only when asked, the cross-bilateral blur keeps depth
edges, every effect combination matches the NumPy twin, and no work is done where
it cannot change the result (early-outs, frustum culling of whole meshes)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.gpu import NOISE_SIZE, Renderer, shader_source
from hbao_wgpu.gpu.raster_camera import aabb_in_frustum
from hbao_wgpu.params import hbao_constants
from hbao_wgpu.validation import twin

from helpers import TOL, interleaved_medians
from helpers import demo as _demo
from helpers import twin_inputs as _twin_inputs

TOL_AO = TOL["gtao"]  # the looser (GTAO) bound of helpers.TOL
TOL_BLUR = TOL["blur"]
SWITCHES = ("ROTATE", "JITTER", "SNAP", "ATTENUATION", "ESTIMATOR", "DIRECTIONS", "STEPS")


def demo(size=48):
    return _demo(size)


def twin_inputs(cam, s):
    return _twin_inputs(cam, s)


# ------------------------------------------------------------- the pass list

PASS_LISTS = [
    (dict(blur="none"), []),
    (dict(blur="gaussian", blur_passes=0), []),  # k = 0 also means no blur dispatch
    (dict(blur="gaussian", blur_passes=1), ["blur_x", "blur_y"]),
    (dict(blur="gaussian", blur_passes=3), ["blur_x", "blur_y"]),  # k passes in one kernel per axis
    (dict(blur="gaussian_wide", blur_passes=3), ["blur_x", "blur_y"]),
    (dict(blur="bilateral", blur_passes=3), ["bilateral_blur_x", "bilateral_blur_y"]),
    (dict(blur="bilateral", blur_passes=0), []),
]


@pytest.mark.parametrize(
    "kw, blur_passes", PASS_LISTS, ids=[f"{k['blur']}{k.get('blur_passes', '')}" for k, _ in PASS_LISTS]
)
def test_pass_list_and_timestamps(renderer, kw, blur_passes):
    mesh, cam = demo(32)
    res = renderer.render(mesh, cam, hb.Settings(**kw))
    # the G-buffer pass writes view z itself; the HBAO pass lists its tiles and the
    # blur's first (wgsl/tiles.wgsl)
    assert res.passes == ["gbuffer", "hbao_tiles", "hbao"] + blur_passes
    if renderer.has_timestamps:  # every pass kind that ran has its GPU time; none that did not
        t = res.times_ms
        assert list(t) == ["gbuffer", "hbao"] + (["blur"] if blur_passes else []), t
        assert all(v > 0 for v in t.values()), t


def test_no_blur_pipeline_is_even_built_without_blur(renderer):
    """A fresh Renderer on the same device, blur off: only the G-buffer and HBAO
    pipelines are compiled (the HBAO pass's two: its tile list and its march)."""
    r = Renderer(renderer.device)
    mesh, cam = demo(16)
    r.render(mesh, cam, hb.Settings(blur="none"))
    assert sorted(name for name, _ in r.compiled) == ["gbuffer", "hbao", "tiles"]
    r.render(mesh, cam, hb.Settings(blur="bilateral"))
    assert sorted(name for name, _ in r.compiled) == [
        "blur",
        "blur",
        "gbuffer",
        "hbao",
        "tiles",
    ]


# ------------------------------------------------------------- the compiled shader

SPECIALISATIONS = [
    hb.Settings(),
    hb.Settings(rotate=False),
    hb.Settings(jitter=False),
    hb.Settings(snap=False),
    hb.Settings(attenuation=False),
    hb.Settings(noise="none"),  # no noise: rotation and jitter compiled out too
    hb.Settings(estimator="gtao"),
    hb.Settings(directions=4, steps=3),
]


def test_each_setting_compiles_its_own_specialisation(renderer):
    mesh, cam = demo(16)
    keys = []
    for s in SPECIALISATIONS:
        renderer.render(mesh, cam, s.replace(blur="none"))
        want = hbao_constants(s.for_size(cam.width, cam.height), NOISE_SIZE)  # resolution 'auto' resolved
        want["TILED"] = 1  # over the tile list (Renderer.tiles, on by default)
        key = ("hbao", tuple(sorted(want.items())))
        assert key in renderer.compiled  # this setting's pipeline was built, with these constants
        keys.append(key)
    assert len(set(keys)) == len(SPECIALISATIONS), "every setting must be its own pipeline"
    assert dict(keys[5][1])["ROTATE"] == 0 and dict(keys[5][1])["JITTER"] == 0
    with pytest.raises(TypeError):
        renderer.compiled[keys[0]] = None  # a read-only record


def test_switches_are_override_constants_not_uniforms():
    """Every switch is a WGSL `override` (a pipeline-creation constant the compiler
    folds, so `if ROTATE { ... }` with ROTATE = false leaves no code), and none of them
    is read from a uniform or buffer at run time."""
    src = shader_source("hbao")
    for name in SWITCHES:
        assert re.search(rf"^override {name}\s*:", src, re.M), name
    params = re.search(r"struct Params \{(.*?)\};", src, re.S).group(1)
    for name in SWITCHES:
        assert name.lower() not in params.lower(), f"{name} must not be a runtime uniform"


def test_switched_off_rotation_and_jitter_do_not_read_the_noise(renderer):
    """With ROTATE and JITTER off the noise texture is not consulted: two different
    noise textures give the identical image (compiled-out code, not a runtime branch)."""
    mesh, cam = demo(32)
    s = hb.Settings(rotate=False, jitter=False, blur="none")
    a = renderer.render(mesh, cam, s.replace(noise="blue")).ao
    b = renderer.render(mesh, cam, s.replace(noise="white", noise_seed=5)).ao
    np.testing.assert_array_equal(a, b)
    on = renderer.render(mesh, cam, hb.Settings(blur="none", noise="white", noise_seed=5)).ao
    assert not np.array_equal(on, b)  # and with them on it is


def test_switched_on_code_is_exactly_what_the_switch_adds(renderer):
    """With the 'none' noise texture (rotation 0, jitter channel 1 -> jit = 1.0) the
    ROTATE/JITTER code computes what the compiled-out default does, so forcing those
    constants on must give the identical image: the switch only adds that code."""
    mesh, cam = demo(32)
    s = hb.Settings(noise="none", blur="none")
    off = renderer.render(mesh, cam, s).ao
    with renderer.force_constants("hbao", ROTATE=1, JITTER=1):
        res = renderer.render(mesh, cam, s)
    assert renderer.pipelines.force == {}, "the forced constants end with the block"
    key = [
        k
        for k in renderer.compiled
        if k[0] == "hbao"
        and dict(k[1])["ROTATE"] == 1
        and dict(k[1])["NOISE_SIZE"] == NOISE_SIZE
        and dict(k[1])["DIRECTIONS"] == 8
    ]
    assert key, "the forced-on pipeline must have been built"
    np.testing.assert_array_equal(res.ao, off)


# What switching an effect off saves in time is measured in benchmarks/times.py effects
# (a speed figure, not a unit test: on a shared 2-core CPU driver a timed assertion
# of a few percent would be flaky).


# ------------------------------------------------------------- every combination stays right

COMBOS = [
    dict(),  # all defaults: rotate, jitter, snap, attenuation on; blue noise; hbao; gaussian 2
    dict(rotate=False, jitter=False, snap=False, attenuation=False, noise="none", blur="none"),
    dict(rotate=True, jitter=False, noise="white", estimator="gtao", blur="bilateral", blur_passes=2),
    dict(rotate=False, jitter=True, snap=True, attenuation=True, blur="gaussian_wide", blur_passes=3),
    dict(snap=False, attenuation=False, estimator="gtao", blur="gaussian", blur_passes=1),
    dict(noise="white", snap=False, blur="bilateral", blur_passes=4, blur_sharpness=2.0),
    dict(noise="none", rotate=True, jitter=True, estimator="gtao", blur="none"),
    dict(attenuation=False, estimator="gtao", blur="gaussian_wide", blur_passes=2),
    dict(directions=4, steps=3, blur="none"),
    dict(directions=12, steps=8, estimator="gtao", blur="bilateral", blur_sharpness=0.0),
    dict(depth_encoding="linear", jitter=False, blur="gaussian", blur_passes=3),
    dict(bias_deg=0.0, strength=2.0, rotate=False, snap=False, blur="bilateral", noise_seed=7),
]


@pytest.mark.parametrize("kw", COMBOS, ids=[",".join(f"{k}={v}" for k, v in c.items()) or "defaults" for c in COMBOS])
def test_effect_combination_matches_twin(renderer, compare, kw):
    mesh, cam = demo(48)
    s = hb.Settings(radius=0.8, **kw)
    res = renderer.render(mesh, cam, s, intermediates=True)
    assert (res.raw_ao < 0.95).mean() > 0.01, "the view must show occlusion for the comparison to mean anything"
    p, noise = twin_inputs(cam, s)
    compare(res.raw_ao, twin.hbao(res.gbuffer, noise, p, s), *TOL_AO, what=f"{kw} raw AO")
    compare(res.ao, twin.blur(res.raw_ao, res.gbuffer, p, s), *TOL_BLUR, what=f"{kw} blur")
    assert len(res.passes) - 3 == len(__import__("hbao_wgpu.params").params.blur_plan(s))  # gbuffer, hbao_tiles, hbao


# ------------------------------------------------------------- cross-bilateral blur keeps edges


def edge_scene(width: int = 64):
    """A box (front face at z = -1.5) covering the left half of the view, floating in
    front of a back wall (z = -4) and floor (y = -1) whose concave corner is a dark AO
    band running across the view; camera above the floor looking down at it."""
    wall = np.array([[-6, -1, -4], [6, -1, -4], [6, 4, -4], [-6, 4, -4]], float)
    floor = np.array([[-6, -1, 0], [6, -1, 0], [6, -1, -4], [-6, -1, -4]], float)
    quads = trimesh.Trimesh(np.concatenate([wall, floor]), [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]], process=False)
    box = trimesh.creation.box(extents=(3.0, 6.0, 0.5))
    box.apply_translation((-1.5, 0.0, -1.75))  # right face at x = 0: silhouette at the view's centre
    # looking down at the corner (a grazing floor would make the dark band one row thin);
    # the eye lies in the box's right face x = 0, so the silhouette is the centre column.
    cam = hb.Camera(eye=(0, 1.5, 0), target=(0, -0.5, -4), fov_y_deg=60, near=0.1, far=20, width=width, height=48)
    return [quads, box], cam


# width 64: the edge at column 32 starts a 4-texel run of the blocked blur (wgsl/blur.wgsl);
# 70: at column 35 it falls inside one, so one invocation's lanes lie on both sides.
@pytest.mark.parametrize("width", [64, 70])
def test_bilateral_blur_keeps_the_depth_edge(renderer, width):
    """Rows through the wall-floor corner, profile across the box's silhouette: the box
    side (x < edge) is open (raw AO 1), the far side starts dark (the corner).  The
    Gaussian averages across the edge: it darkens the box's last pixels and lightens
    the corner's first ones.  The bilateral weight exp(-(dz * sharpness / R)^2) with
    dz >= 2.5, sharpness 8, R = 0.5 is exp(-1600) = 0 across the edge, so each side
    keeps only its own values."""
    mesh, cam = edge_scene(width)
    base = hb.Settings(radius=0.6, bias_deg=10.0, blur_passes=4)  # sigma 2 px, half-width 6 px
    g = renderer.render(mesh, cam, base.replace(blur="gaussian_wide"), intermediates=True)
    b = renderer.render(mesh, cam, base.replace(blur="bilateral"), intermediates=True)
    alone = renderer.render(mesh[1:], cam, base, intermediates=True).gbuffer  # the box by itself
    near = np.sum(alone[..., :3] ** 2, -1) > 0.25
    e = width // 2  # first far-side column
    assert np.all(near.sum(axis=1) == e) and near[:, :e].all(), "the box must cover exactly the left half"
    dark = np.nonzero(g.raw_ao[:, e : e + 3].mean(1) < 0.9)[0]  # the corner's rows
    assert len(dark) >= 3, "the wall-floor corner must be dark next to the edge"
    raw = g.raw_ao[dark].mean(0)
    prof_g, prof_b = g.ao[dark].mean(0), b.ao[dark].mean(0)
    assert np.all(g.raw_ao[dark, e - 6 : e] == 1.0), "box side must be open in the raw AO"
    contrast = 1.0 - raw[e : e + 3].mean()
    # Box side, 3 px next to the edge: the Gaussian bleeds corner darkness in; sigma 2 px
    # puts ~30% of the weight across the edge at the last box pixel (less after the
    # vertical pass mixes in open rows; measured bleed 0.05 = 0.23 x contrast), so
    # asserted: >= 0.1 x contrast.
    bleed_g = 1.0 - prof_g[e - 3 : e].min()
    bleed_b = 1.0 - prof_b[e - 3 : e].min()
    assert bleed_g > 0.1 * contrast, (bleed_g, contrast)
    assert bleed_b < 1e-4, f"bilateral must not darken the box side: {bleed_b}"  # weights exp(-1600) underflow to 0
    # Far side, first 2 px: the Gaussian lifts the corner towards the open box side
    # (about half the weight there lies across the edge); the bilateral keeps it dark.
    # Measured: contrast 0.23, Gaussian 0.90, bilateral 0.79 (a gap of 0.5 x contrast);
    # asserted: a gap of at least 0.25 x contrast.
    assert prof_b[e : e + 2].mean() < prof_g[e : e + 2].mean() - 0.25 * contrast, (prof_b[e : e + 2], prof_g[e : e + 2])
    # Both blurs blur within a side: away from the edge they agree closely (the
    # bilateral differs only where depth changes fast, so this is loose).
    assert np.abs(prof_b[e + 8 : e + 20] - prof_g[e + 8 : e + 20]).max() < 0.5 * contrast


# ------------------------------------------------------------- no work where it cannot matter


def three_boxes():
    """One box in view, one behind the camera, one far off to the side."""
    parts = []
    for c in ((0, 0, 0), (0, 0, 12), (40, 0, 0)):
        b = trimesh.creation.box(extents=(1, 1, 1))
        b.apply_translation(c)
        parts.append(b)
    floor = trimesh.creation.box(extents=(3, 0.1, 3))
    floor.apply_translation((0, -0.55, 0))
    parts.append(floor)
    return parts, hb.Camera(eye=(0, 1.5, 4), target=(0, 0, 0), near=0.1, far=30, width=48, height=40)


def test_frustum_culling_draws_only_visible_parts(renderer):
    parts, cam = three_boxes()
    soup = hb.to_soup(parts)
    assert [n for _, n, _ in soup.parts] == [12, 12, 12, 12]
    culled = renderer.render(soup, cam, intermediates=True)
    assert culled.draws == 2  # the box in view and the floor
    renderer.cull = False
    try:
        full = renderer.render(soup, cam, intermediates=True)
    finally:
        renderer.cull = True
    assert full.draws == 4
    np.testing.assert_array_equal(culled.gbuffer, full.gbuffer)
    np.testing.assert_array_equal(culled.ao, full.ao)


def test_aabb_frustum_test_is_conservative():
    cam = hb.Camera(eye=(0, 0, 0), target=(0, 0, -1), fov_y_deg=90, near=1, far=10, width=10, height=10)
    box = lambda lo, hi: np.array([lo, hi], float)
    assert aabb_in_frustum(box((-1, -1, -6), (1, 1, -4)), cam)  # inside
    assert aabb_in_frustum(box((-1, -1, -2), (1, 1, 5)), cam)  # straddles the near plane
    assert aabb_in_frustum(box((-50, -50, -50), (50, 50, 50)), cam)  # contains the frustum
    assert aabb_in_frustum(box((4.5, -1, -5.5), (6, 1, -4.5)), cam)  # pokes in at the right edge
    assert not aabb_in_frustum(box((-1, -1, 1), (1, 1, 3)), cam)  # behind the camera
    assert not aabb_in_frustum(box((-1, -1, -20), (1, 1, -11)), cam)  # beyond far
    assert not aabb_in_frustum(box((6, -1, -5.5), (8, 1, -4.5)), cam)  # right of the frustum
    assert not aabb_in_frustum(box((-1, 3, -2.5), (1, 4, -2)), cam)  # above it


def test_all_background_frame_costs_a_fraction_of_a_full_frame(renderer):
    """Same scene, 192x192: the camera turned away (every part culled, every pixel
    background) vs looking into the corner (>90% covered).  The HBAO pass marches only
    the tiles its tile list holds (wgsl/tiles.wgsl), none here, so the background frame
    pays the list alone.  Measured on lavapipe (minima): HBAO pass 0.42-0.43 vs 4.7-5.7
    ms (0.08-0.09 of it; before the list 1.7 vs 4.8 ms, 0.30-0.36: lavapipe runs a
    workgroup's code under an empty lane mask too), G-buffer ~0.3 vs ~2.3 ms.  Culling
    is proven by the draw count (0 draws), not by time: the G-buffer times are a few
    tenths of a ms, where fixed pass overhead and other load on the machine decide.
    Asserted: the HBAO pass's minimum over 7 interleaved runs below 1/4 of the full
    frame's (other load only adds time, so minima are the stable statistic).  It fails
    if the background tiles were marched (about a third of a full frame: the figure
    before the list) or background pixels marched as surface pixels do (a full frame).
    The blur passes also return at once on background pixels, but at this size their
    time is the fixed cost of 4 dispatches (~2.5 ms either way on lavapipe), so they
    are reported, not asserted."""
    if not renderer.has_timestamps:
        pytest.skip("this adapter has no timestamp queries")
    mesh = hb.to_soup(hb.demo_scene().split(only_watertight=False))  # one part per object
    assert len(mesh.parts) == 7
    full_cam = hb.Camera(
        eye=(0.5, 1.0, 0.5), target=(-2, 0.5, -2), fov_y_deg=60, near=0.1, far=20, width=192, height=192
    )
    away_cam = hb.Camera(eye=(0.5, 1.0, 0.5), target=(3, 3.5, 3), fov_y_deg=60, near=0.1, far=20, width=192, height=192)
    s = hb.Settings()
    full = renderer.render(mesh, full_cam, s, intermediates=True)
    away = renderer.render(mesh, away_cam, s, intermediates=True)
    assert (np.sum(full.gbuffer[..., :3] ** 2, -1) > 0.25).mean() > 0.9, "the full frame must be covered"
    assert away.draws == 0 and np.all(away.ao == 1.0)
    runs = {"full": [], "away": []}
    timed = lambda c, k: runs[k].append(renderer.render(mesh, c, s).times_ms) or 0.0
    interleaved_medians(lambda: timed(full_cam, "full"), lambda: timed(away_cam, "away"), 7)
    med = {k: {p: float(np.median([t[p] for t in v[1:]])) for p in v[0]} for k, v in runs.items()}
    low = {k: {p: float(np.min([t[p] for t in v[1:]])) for p in v[0]} for k, v in runs.items()}
    print("all-background vs full frame, GPU ms: median", med, "min", low)
    assert low["away"]["hbao"] < 0.25 * low["full"]["hbao"], (low, med)
