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


# ---------------------------------------------------------------- depth alone


def _depth_only_case(renderer, camera, estimator="hbao"):
    """sphere_on_floor's G-buffer and AO from its true normals, its depth with NaN on
    background, and the AO from that depth alone (intermediates: the derived normals)."""
    from helpers import sphere_on_floor

    mesh, _ = sphere_on_floor()
    s = hb.Settings(radius=1.5, estimator=estimator)
    res = renderer.render(mesh, camera, s, intermediates=True)
    d = np.where(fg_mask(res.gbuffer), res.gbuffer[..., 3], np.nan)
    return res, d, renderer.render_gbuffer_input(None, d, camera, s, intermediates=True), s


def _cameras():
    from helpers import sphere_on_floor

    cam = sphere_on_floor()[1]
    ortho = hb.Camera.orthographic(
        half_height=2.6, eye=cam.eye, target=cam.target, near=0.5, far=30, width=96, height=80
    )
    return {"perspective": cam, "ortho": ortho}


@pytest.mark.parametrize("kind", ["perspective", "ortho"])
def test_normals_pass_matches_twin(renderer, kind):
    """wgsl/normals.wgsl == twin.derive_normals on the same depth: the same float32
    formula, so only inverseSqrt's last bit differs (measured max 6e-8); a different
    neighbour choice on one texel changes a normal by > 1e-2.  The depth goes through
    unchanged and background stays background."""
    from hbao_wgpu.camera import Projection
    from hbao_wgpu.gbuffer import prepare_gbuffer
    from hbao_wgpu.params import gpu_constants
    from hbao_wgpu.validation import twin

    cam = _cameras()[kind]
    res, d, dep, s = _depth_only_case(renderer, cam)
    assert dep.passes[:2] == ["linearize_depth", "normals"]
    g_in, _ = prepare_gbuffer(None, d, cam, "ogl")
    p = gpu_constants(s, Projection.from_camera(cam), cam.width, cam.height)
    want = twin.derive_normals(twin.linearize_depth(g_in, p, "ogl"), p)
    assert np.abs(dep.gbuffer[..., :3] - want).max() < 1e-5
    fg = ~np.isnan(d)
    assert np.array_equal(fg_mask(dep.gbuffer), fg) and np.array_equal(dep.gbuffer[fg, 3], res.gbuffer[fg, 3])
    assert (
        "normals" not in res.passes
        and "normals" not in renderer.render_gbuffer_input(res.gbuffer[..., :3], res.gbuffer[..., 3], cam, s).passes
    )


def _silhouette_band(g, z, width=3):
    """Foreground pixels within `width` pixels of background or of a depth jump (> 5%)."""
    from scipy import ndimage

    fg = fg_mask(g)
    jump = np.zeros_like(fg)
    jump[:, 1:] |= np.abs(np.diff(z, axis=1)) > 0.05 * np.abs(z[:, 1:])
    jump[1:, :] |= np.abs(np.diff(z, axis=0)) > 0.05 * np.abs(z[1:, :])
    return fg & ndimage.binary_dilation(~fg | jump, iterations=width)


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("kind", ["perspective", "ortho"])
def test_depth_only_ao_is_the_normal_input_ao_away_from_silhouettes(renderer, kind, estimator):
    """AO from depth alone is the AO from the true normals, away from silhouettes: there
    the derived normal is the face's own (flat triangles) except on the facets' edges
    of the tessellated sphere, which tilt it a few degrees.  Measured (96 x 80, R 1.5):
    mean |diff| <= 1.4e-4, max <= 0.022 (HBAO, orthographic); bounds 5e-4 and 0.05 (a
    floor normal tilted to face the camera darkens the floor by > 0.1).  At silhouettes
    the nearer-neighbour rule keeps the normal on its own surface: every rim pixel
    within 15 degrees of the true normal (measured 100%; always taking the neighbour
    ahead leaves 80-85%); the bound is 98%."""
    from hbao_wgpu.camera import Projection
    from hbao_wgpu.params import gpu_constants
    from hbao_wgpu.validation import twin

    cam = _cameras()[kind]
    res, d, dep, s = _depth_only_case(renderer, cam, estimator)

    z = twin.linearize_depth(res.gbuffer, gpu_constants(s, Projection.from_camera(cam), 96, 80), "ogl")
    band = _silhouette_band(res.gbuffer, z)
    away = fg_mask(res.gbuffer) & ~band
    assert away.mean() > 0.4 and (res.ao[away] < 0.95).mean() > 0.02  # enough occluded, non-rim pixels
    diff = np.abs(dep.ao - res.ao)[away]
    assert diff.mean() < 5e-4 and diff.max() < 0.05, (diff.mean(), diff.max())
    rim = _silhouette_band(res.gbuffer, z, width=1)
    cos = np.sum(dep.gbuffer[..., :3] * res.gbuffer[..., :3], -1)[rim]
    assert (cos > np.cos(np.radians(15))).mean() > 0.98, (cos > np.cos(np.radians(15))).mean()


def test_depth_only_background_and_bad_input(renderer):
    """Depth alone: its clear value (1.0 'ogl', 0.0 'linear') and non-finite depths are
    background (AO 1); anything else outside the encoding, a wrong shape, or a missing
    depth is refused."""
    cam = hb.Camera(width=8, height=6)
    for enc, clear in (("ogl", 1.0), ("linear", 0.0)):
        d = np.full((6, 8), clear)
        d[0, 0], d[0, 1] = np.nan, np.inf
        res = renderer.render_gbuffer_input(None, d, cam, hb.Settings(depth_encoding=enc), intermediates=True)
        assert np.all(res.ao == 1.0) and not fg_mask(res.gbuffer).any()
    with pytest.raises(ValueError, match="'ogl' depth must be in"):
        renderer.render_gbuffer_input(None, np.full((6, 8), 1.5), cam)
    with pytest.raises(ValueError, match=r"depth must be \(H, W\)"):
        renderer.render_gbuffer_input(None, np.zeros((6, 8, 1)), cam)
    with pytest.raises(TypeError, match="needs depth and projection"):
        hb.ao_from_gbuffer(None, None, cam)
    with pytest.raises(TypeError, match="needs depth and projection"):
        hb.ao_from_gbuffer(depth=np.zeros((6, 8)))
