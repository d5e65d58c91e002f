"""Settings.resolution: AO marched at half or quarter resolution on a downsampled view
z, blurred there and upsampled depth- and normal-aware.  The GPU matches the twin at
every step, edges do not bleed, odd sizes work, and full resolution is unchanged (the
golden test)."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.validation import twin

from helpers import TOL, compare, demo, fg_mask, twin_inputs

RES = ["half", "quarter"]


@pytest.mark.parametrize("blur", ["gaussian", "bilateral", "none"])
@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("resolution", RES)
def test_gpu_matches_twin_at_lower_resolution(renderer, save_failure_images, resolution, estimator, blur):
    mesh, cam = demo(45, 37)  # sizes that 2 and 4 do not divide
    s = hb.Settings(resolution=resolution, estimator=estimator, blur=blur)
    res = renderer.render(mesh, cam, s, intermediates=True)
    f = {"half": 2, "quarter": 4}[resolution]
    assert res.raw_ao.shape == (-(-37 // f), -(-45 // f)) and res.ao.shape == (37, 45)
    p, noise = twin_inputs(cam, s)
    compare(res.raw_ao, twin.hbao(res.gbuffer, noise, p, s), *TOL[estimator], save_failure_images, "raw AO")
    # the later steps from the GPU's own raw AO, so only their own rounding counts
    want = twin.upsample(twin.blur(res.raw_ao, res.gbuffer, p, s), res.gbuffer, p, s)
    compare(res.ao, want, *TOL["blur"], save_failure_images, "blurred + upsampled AO")


def test_lower_resolution_passes_run_only_when_asked(renderer):
    mesh, cam = demo(16)
    full = renderer.render(mesh, cam)
    half = renderer.render(mesh, cam, hb.Settings(resolution="half"))
    assert "downsample" not in full.passes and "upsample" not in full.passes
    assert half.passes[:2] == ["gbuffer", "downsample"] and half.passes[-1] == "upsample"
    if renderer.has_timestamps:
        assert set(half.times_ms) == {"gbuffer", "downsample", "hbao", "blur", "upsample"}


def _bilinear(lo, h, w, f):
    """Plain bilinear upsampling (source texel f*i sits at full pixel f*i), clamped."""
    ys, xs = np.arange(h) / f, np.arange(w) / f
    y0, x0 = np.minimum(ys.astype(int), lo.shape[0] - 1), np.minimum(xs.astype(int), lo.shape[1] - 1)
    y1, x1 = np.minimum(y0 + 1, lo.shape[0] - 1), np.minimum(x0 + 1, lo.shape[1] - 1)
    fy, fx = (ys - y0)[:, None], (xs - x0)[None, :]
    return (
        lo[y0][:, x0] * (1 - fy) * (1 - fx)
        + lo[y0][:, x1] * (1 - fy) * fx
        + lo[y1][:, x0] * fy * (1 - fx)
        + lo[y1][:, x1] * fy * fx
    )


def _edges(z, fg):
    """Surface pixels next to a view-z jump of more than 0.3 units (the AO radius is 0.5)."""
    edge = np.zeros_like(z, bool)
    for ax in (0, 1):
        d = np.abs(np.diff(z, axis=ax)) > 0.3
        if ax == 0:
            edge[1:] |= d
            edge[:-1] |= d
        else:
            edge[:, 1:] |= d
            edge[:, :-1] |= d
    return edge & fg


@pytest.mark.parametrize("resolution", RES)
def test_upsampling_does_not_bleed_across_depth_edges(renderer, resolution):
    """A field smooth along each surface and discontinuous across depth edges (a
    function of view z), sampled on the source texels and upsampled: the depth- and
    normal-aware upsample (twin.upsample, which the GPU matches above) keeps each side
    of an edge to itself; plain bilinear mixes them."""
    mesh, cam = demo(96)
    s = hb.Settings(resolution=resolution)
    g = renderer.render(mesh, cam, s, intermediates=True).gbuffer
    p, _ = twin_inputs(cam, s)
    z = twin.linearize_depth(g, p, "ogl")
    fg = fg_mask(g)
    field = np.where(fg, 0.5 + 0.5 * np.sin(3.0 * z), 1.0).astype(np.float32)
    f = {"half": 2, "quarter": 4}[resolution]
    lo = field[::f, ::f]
    edge = _edges(z, fg)
    assert edge.sum() > 100
    aware = np.abs(twin.upsample(lo, g, p, s) - field)[edge].mean()
    plain = np.abs(_bilinear(lo, *field.shape, f) - field)[edge].mean()
    print(f"{resolution}: edge error aware {aware:.4f}, bilinear {plain:.4f}")
    # measured at 96 px: half 0.021 against 0.150, quarter 0.077 against 0.207 (at
    # quarter more pixels near thin parts have no corner texel on their own surface)
    assert aware < {"half": 0.25, "quarter": 0.5}[resolution] * plain, (aware, plain)


def test_upsampled_ao_is_closer_to_full_resolution_at_edges_than_bilinear(renderer):
    """End to end on the demo: near depth edges half-resolution AO upsampled by the
    pass is closer to the full-resolution AO than bilinear upsampling of the same AO
    (measured 0.0205 against 0.0253 at 64 px: most of the edge error is the coarser
    sampling itself, which no upsample can undo)."""
    mesh, cam = demo(64)
    s = hb.Settings(radius=0.5, blur="none", bias_deg=0.0, noise="none")  # no per-pixel pattern to differ
    full = renderer.render(mesh, cam, s, intermediates=True)
    half = renderer.render(mesh, cam, s.replace(resolution="half"), intermediates=True)
    z = twin.linearize_depth(full.gbuffer, twin_inputs(cam, s)[0], "ogl")
    edge = _edges(z, fg_mask(full.gbuffer))
    aware = np.abs(half.ao - full.ao)[edge].mean()
    plain = np.abs(_bilinear(half.raw_ao, 64, 64, 2) - full.ao)[edge].mean()
    assert aware < plain, (aware, plain)


@pytest.mark.parametrize("resolution", RES)
def test_lower_resolution_stays_close_to_full(renderer, resolution):
    """Away from edges the lower resolutions estimate the same AO (mean difference on the
    demo scene, measured 0.015 at half and 0.022 at quarter at 64x48; the bound is twice that)."""
    mesh, cam = demo(64, 48)
    full = renderer.render(mesh, cam)
    low = renderer.render(mesh, cam, hb.Settings(resolution=resolution))
    d = np.abs(low.ao - full.ao).mean()
    assert d < {"half": 0.03, "quarter": 0.045}[resolution], d
    assert np.all(np.isfinite(low.ao)) and low.ao.min() >= 0 and low.ao.max() <= 1


@pytest.mark.parametrize("resolution", RES)
def test_flat_blocks_are_within_the_bound_of_the_weighted_upsample(renderer, monkeypatch, resolution):
    """upsample.wgsl's flat blocks (four surface corners whose AO spreads at most
    UPSAMPLE_FLAT) take the bilinear blend: on the demo's blurred AO that differs from
    the full depth- and normal-weighted upsample by at most UPSAMPLE_FLAT, and the flat
    path is taken (it changes some pixels: most flat blocks are open surface, AO 1,
    where both paths give 1 exactly)."""
    mesh, cam = demo(96)
    s = hb.Settings(resolution=resolution, blur="bilateral")
    res = renderer.render(mesh, cam, s, intermediates=True)
    p, _ = twin_inputs(cam, s)
    lo = twin.blur(res.raw_ao, res.gbuffer, p, s)
    fast = twin.upsample(lo, res.gbuffer, p, s)
    monkeypatch.setattr(twin.blur_pass, "UPSAMPLE_FLAT", np.float32(-1.0))  # no block is flat; upsample reads it there
    weighted = twin.upsample(lo, res.gbuffer, p, s)
    d = np.abs(fast - weighted)
    assert d.max() <= np.float32(1 / 255), d.max()
    # measured at 96 px: 4.9 % (half) and 7.2 % (quarter) of the pixels differ at all
    assert (d > 0).mean() > 0.02, (d > 0).mean()


def test_default_resolution_is_half_for_large_images_only(renderer):
    """The defaults march at half resolution from 256 px on the shorter side (a
    downsample and an upsample run; AOResult.resolution says so) and at full below."""
    mesh, _ = demo()
    small = renderer.render(mesh, hb.demo_camera(255, 300))
    large = renderer.render(mesh, hb.demo_camera(256, 300), intermediates=True)
    assert small.resolution == "full" and "downsample" not in small.passes
    assert large.resolution == "half" and {"downsample", "upsample"} <= set(large.passes)
    assert large.raw_ao.shape == (150, 128) and large.ao.shape == (300, 256)
