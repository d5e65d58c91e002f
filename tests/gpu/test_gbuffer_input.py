"""Your own G-buffer (hb.ao_from_gbuffer / Renderer.render_gbuffer_input): every
input is either used by a stated rule (normalise, flip, background) or refused
with a ValueError before GPU work; never a NaN (hbao_wgpu/gbuffer.py has the rules)."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb

from helpers import demo, fg_mask

BLURS = ["gaussian", "bilateral", "none"]


@pytest.fixture(scope="module")
def own(renderer):
    """The demo's G-buffer in both encodings, from this library's own G-buffer pass."""
    mesh, cam = demo(48)
    return {
        enc: (renderer.render(mesh, cam, hb.Settings(depth_encoding=enc), intermediates=True).gbuffer, cam)
        for enc in ("ogl", "linear")
    }


def _ao(renderer, g, cam, **kw):
    s = hb.Settings(**kw)
    return renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, s).ao


@pytest.mark.parametrize("blur", BLURS)
@pytest.mark.parametrize(
    "enc, bad",
    [("ogl", 1.005), ("ogl", -0.01), ("ogl", 1e6), ("ogl", -1e6), ("linear", 0.0), ("linear", -2.0)],
)
def test_depth_outside_the_encoding_is_refused(renderer, own, monkeypatch, enc, bad, blur):
    g, cam = own[enc]
    g = g.copy()
    fg = fg_mask(g)
    g[np.argwhere(fg)[5][0], np.argwhere(fg)[5][1], 3] = bad
    monkeypatch.setattr(renderer, "_run", lambda *a, **k: pytest.fail("GPU work before the check"))
    with pytest.raises(ValueError, match=f"'{enc}' depth .* 1 pixels"):
        _ao(renderer, g, cam, depth_encoding=enc, blur=blur)


@pytest.mark.parametrize("blur", BLURS)
@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("enc", ["ogl", "linear"])
def test_depth_at_the_ends_of_the_range_gives_finite_ao(renderer, own, enc, estimator, blur):
    """'ogl' depth exactly 0 (near) and 1 (far); 'linear' depths from 1e-9 to 1e12."""
    g, cam = own[enc]
    g = g.copy()
    fg = fg_mask(g)
    ends = (0.0, 1.0) if enc == "ogl" else (1e-9, 1e12)
    idx = np.argwhere(fg)
    for k, (i, j) in enumerate(idx[::7]):
        g[i, j, 3] = ends[k % 2]
    ao = _ao(renderer, g, cam, depth_encoding=enc, estimator=estimator, blur=blur)
    assert np.all(np.isfinite(ao)) and ao.min() >= 0 and ao.max() <= 1


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("factor", [0.3, 0.6, 2.5])
def test_normal_length_does_not_matter(renderer, own, estimator, factor):
    """Normals of any non-zero length are normalised: shorter than 0.5 no longer reads as
    background, and GTAO no longer depends on the length (x0.6 changed it by up to 0.40)."""
    g, cam = own["ogl"]
    ref = _ao(renderer, g, cam, estimator=estimator, blur="none")
    g2 = g.copy()
    g2[..., :3] *= factor
    got = _ao(renderer, g2, cam, estimator=estimator, blur="none")
    # renormalising changes a normal by float32 rounding only (~1e-7); a texel read as
    # background or a flipped horizon test would move AO by >= 1e-2
    np.testing.assert_allclose(got, ref, atol=1e-4)


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
def test_back_facing_normals_are_flipped(renderer, own, estimator):
    g, cam = own["linear"]
    ref = _ao(renderer, g, cam, estimator=estimator, blur="none", depth_encoding="linear")
    g2 = g.copy()
    g2[::2, :, :3] *= -1  # every other row faces away from the camera
    got = _ao(renderer, g2, cam, estimator=estimator, blur="none", depth_encoding="linear")
    np.testing.assert_array_equal(got, ref)  # negation is exact, so is flipping it back


def test_zero_normal_is_background_whatever_its_depth(renderer, own):
    g, cam = own["ogl"]
    g2 = g.copy()
    g2[:10, :, :3] = 0.0
    g2[:10, :, 3] = 7.5  # outside [0, 1], but ignored: it is background
    ao = renderer.render_gbuffer_input(g2[..., :3], g2[..., 3], cam, hb.Settings(blur="none")).ao
    assert np.all(ao[:10] == 1.0)


def test_own_gbuffer_goes_through_bit_for_bit(renderer, own):
    for enc, (g, cam) in own.items():
        s = hb.Settings(depth_encoding=enc)
        got = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, s, intermediates=True).gbuffer
        np.testing.assert_array_equal(got.view(np.uint32), g.view(np.uint32))


@pytest.mark.parametrize(
    "normals, depth, proj, err, needle",
    [
        (np.zeros((4, 4, 3)), np.zeros((4, 4)), np.full((4, 4), np.nan), ValueError, "finite"),
        (np.zeros((4, 4, 3)), np.zeros((4, 4)), hb.Projection(1, 1, -1.5, -1), None, None),
        (np.full((4, 4, 3), np.nan), np.zeros((4, 4)), None, ValueError, "normals must be finite"),
        (np.zeros((4, 4, 2)), np.zeros((4, 4)), None, ValueError, r"\(H, W, 3\)"),
        (np.zeros((4, 4, 3)), np.zeros((4, 5)), None, ValueError, "depth must be"),
        (np.zeros((4, 4, 3), bool), np.zeros((4, 4)), None, TypeError, "real numbers"),
    ],
)
def test_bad_arrays_and_projections_are_refused_before_gpu_work(
    renderer, monkeypatch, normals, depth, proj, err, needle
):
    cam = hb.Camera(width=4, height=4)
    if err is None:  # a valid all-background input: AO 1 everywhere
        assert np.all(renderer.render_gbuffer_input(normals, depth, proj).ao == 1.0)
        return
    monkeypatch.setattr(renderer, "_run", lambda *a, **k: pytest.fail("GPU work before the check"))
    with pytest.raises(err, match=needle):
        renderer.render_gbuffer_input(normals, depth, proj if proj is not None else cam)
