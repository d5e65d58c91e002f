"""Settings, Camera and Projection validate what they are given: wrong types raise
TypeError, bad values ValueError, NumPy scalars are accepted alike everywhere, and
each message names the input and what is allowed (CPU only)."""

from __future__ import annotations

import numpy as np
import pytest
from pyglm import glm

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"directions": 6}, "multiple of 4"),
        ({"directions": 0}, "directions"),
        ({"steps": 0}, "steps"),
        ({"radius": 0.0}, "radius"),
        ({"radius": float("nan")}, "radius"),
        ({"bias_deg": 90}, "bias_deg"),
        ({"blur": "box"}, "blur must be one of"),
        ({"noise": "pink"}, "noise must be one of"),
        ({"estimator": "ssao"}, "estimator"),
        ({"blur_passes": -1}, "blur_passes"),
    ],
)
def test_bad_setting_values(kw, needle):
    with pytest.raises(ValueError, match=needle):
        hb.Settings(**kw)


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"rotate": 1}, "True or False"),
        ({"steps": 2.5}, "integer"),
        ({"directions": "8"}, "integer"),
        ({"radius": "0.5"}, "number"),
        ({"radius": True}, "number"),
        ({"blur": 3}, "one of"),
    ],
)
def test_wrong_setting_types(kw, needle):
    with pytest.raises(TypeError, match=needle):
        hb.Settings(**kw)


def test_numpy_scalars_are_accepted_everywhere_alike():
    s = hb.Settings(directions=np.int64(8), steps=np.int32(4), radius=np.float32(0.5), rotate=np.bool_(False))
    assert (s.directions, s.steps, s.radius, s.rotate) == (8, 4, 0.5, False)
    assert type(s.directions) is int and type(s.radius) is float and type(s.rotate) is bool
    c = hb.Camera(width=np.int64(64), height=np.int16(32), fov_y_deg=np.float32(45), near=np.float64(0.5))
    assert (c.width, c.height, c.fov_y_deg, c.near) == (64, 32, 45.0, 0.5)
    assert hb.Settings(directions=np.int64(8)) == hb.Settings(directions=8)


def test_preset_with_an_unknown_setting_names_it():
    with pytest.raises(ValueError, match=r"unknown setting\(s\) \['bogus'\]"):
        hb.Settings.preset("low", bogus=1)


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"near": 0.0}, "near must be in"),
        ({"near": -1.0}, "near must be in"),
        ({"near": 1.0, "far": 1.0}, "far must be at least 1.0001 x near"),
        ({"near": 0.1, "far": 0.1 * (1 + 1e-12)}, "far must be at least"),
        ({"near": 1e30, "far": 2e30}, "near must be in"),
        ({"near": 1.0, "far": 1e8}, "far/near"),
        ({"width": 0}, "width"),
        ({"height": 100000}, "height"),
        ({"fov_y_deg": 180}, "fov_y_deg"),
        ({"fov_y_deg": 179.999999}, "fov_y_deg must be in"),
        ({"fov_y_deg": 1e-320}, "fov_y_deg must be in"),
        ({"eye": (0, 0, 0), "target": (0, 0, 0)}, "eye and target"),
        ({"eye": (0, float("nan"), 1)}, "finite"),
        ({"eye": (1e300, 0, 0)}, "from the eye; at most"),
        ({"up": (0, 0, 0)}, "zero vector"),
        ({"eye": (0, 5, 0), "up": (0, 1, 0)}, "parallel"),
    ],
)
def test_bad_camera(kw, needle):
    with pytest.raises(ValueError, match=needle):
        hb.Camera(**kw)


@pytest.mark.parametrize("kw", [{"width": 64.0}, {"height": "64"}, {"near": "0.1"}, {"fov_y_deg": None}])
def test_wrong_camera_types(kw):
    with pytest.raises(TypeError, match="camera"):
        hb.Camera(**kw)


def test_every_accepted_camera_has_a_valid_projection():
    """The Camera's bounds are exactly what a float32 projection holds: at the corners of
    the accepted ranges the projection validates and round-trips near and far."""
    for fov in (1e-3, 179.0):
        for near, far in ((1e-15, 1e-15 * 1.0001), (1e-15, 1e-8), (1e8, 1e15), (1e15 / 1.0001, 1e15)):
            c = hb.Camera(fov_y_deg=fov, near=near, far=far, width=16, height=9)
            p = Projection.from_camera(c)
            # glm's float32 p22 = -(f+n)/(f-n) carries a relative error ~eps32, which far =
            # p23 / (p22 + 1) amplifies by ~far/near; near is well conditioned
            far_tol = 1e-3 + 2 * float(np.finfo(np.float32).eps) * far / near
            assert p.near == pytest.approx(near, rel=1e-3), (fov, near, far)
            assert p.far == pytest.approx(far, rel=far_tol), (fov, near, far)


@pytest.mark.parametrize(
    "args, needle",
    [
        ((0, 0, 0, 0), "must be > 0"),
        ((1, 1, float("nan"), -1), "finite"),
        ((1, 1, -1.0, -1), "p22"),
        ((1, 1, -2.0, 1.0), "p23"),
        ((1e39, 1, -2.0, -1.0), "float32 range"),
    ],
)
def test_projection_validates_its_entries(args, needle):
    with pytest.raises(ValueError, match=needle):
        Projection(*args)


def test_projection_wrong_types():
    with pytest.raises(TypeError):
        Projection("1", 1, -2, -1)
    with pytest.raises(TypeError):
        Projection.from_matrix([[1, 2], "ab"])


def test_bad_projection_matrix():
    skewed = np.array(glm.perspective(1.0, 1.0, 0.1, 10.0), np.float64)
    skewed[3, 0] = 0.3  # w depends on x: no perspective or orthographic camera makes this
    with pytest.raises(ValueError, match="perspective"):
        Projection.from_matrix(skewed)
    with pytest.raises(ValueError, match="finite"):
        Projection.from_matrix(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="shape"):
        Projection.from_matrix(np.eye(3))


def test_layers_takes_a_count_or_auto():
    """Settings.layers: 1, 2 (NumPy integers too) or 'auto'; anything else is a clear error."""
    assert hb.Settings(layers="auto").layers == "auto" and hb.Settings(layers=np.int64(2)).layers == 2
    for bad, err in (
        (3, ValueError),
        (0, ValueError),
        ("Auto", ValueError),
        ("2", ValueError),
        (True, TypeError),
        (2.0, TypeError),
    ):
        with pytest.raises(err, match=r"settings.layers must be an integer in \[1, 2\] or one of \['auto'\]"):
            hb.Settings(layers=bad)
    typ = {name: t for name, t, _ in hb.settings.fields_for_cli()}["layers"]
    assert typ("2") == 2 and typ("auto") == "auto"


def test_auto_resolution_follows_the_image_size():
    """Settings.resolution 'auto' (the default) is half from AUTO_HALF_MIN_SIDE on the
    shorter side and full below it; a set resolution is kept; an unresolved 'auto'
    cannot give a resolution factor."""
    from hbao_wgpu.params import resolution_factor
    from hbao_wgpu.settings import AUTO_HALF_MIN_SIDE as N

    s = hb.Settings()
    assert s.resolution == "auto"
    assert s.for_size(N, N).resolution == "half" and s.for_size(4 * N, N).resolution == "half"
    assert s.for_size(N - 1, 4 * N).resolution == "full" and s.for_size(8, 8).resolution == "full"
    for res in ("full", "half", "quarter"):
        assert hb.Settings(resolution=res).for_size(8 * N, 8 * N).resolution == res
    with pytest.raises(ValueError, match="for_size"):
        resolution_factor(s)


@pytest.mark.parametrize(
    ("side", "width", "height", "want"),
    [
        (128, 256, 256, "half"),  # 128 texels at half
        (128, 511, 2000, "half"),  # quarter would give 127.75 on the shorter side
        (128, 512, 512, "quarter"),
        (256, 256, 256, "full"),
        (256, 1920, 1080, "quarter"),  # 270 texels
        (512, 1920, 1080, "half"),  # 540
        (512, 300, 300, "full"),  # none keeps 512: full
        (4096, 8, 8, "full"),
    ],
)
def test_ao_min_side_picks_the_coarsest_resolution_that_keeps_it(side, width, height, want):
    """Settings.ao_min_side > 0: resolution 'auto' is the coarsest of quarter, half and full
    whose AO grid keeps that many texels on the image's shorter side; a set resolution
    ignores it; a negative or fractional side is refused."""
    s = hb.Settings(ao_min_side=side)
    assert s.for_size(width, height).resolution == want
    assert s.replace(resolution="quarter").for_size(width, height).resolution == "quarter"
    for bad in (-1, 1.5, "128"):
        with pytest.raises((ValueError, TypeError), match="ao_min_side"):
            hb.Settings(ao_min_side=bad)


@pytest.mark.parametrize(
    ("side", "coarsest", "width", "height", "want"),
    [
        (512, "half", 3840, 2160, "half"),  # quarter keeps 540 but is coarser than allowed
        (512, "quarter", 3840, 2160, "quarter"),
        (512, "half", 1920, 1080, "half"),
        (512, "half", 1023, 4000, "full"),  # half would keep 511.5
        (128, "full", 512, 512, "full"),
        (0, "full", 512, 512, "full"),  # the defaults' rule (half from 256 px) is bounded too
        (0, "half", 512, 512, "half"),
    ],
)
def test_ao_coarsest_bounds_what_auto_picks(side, coarsest, width, height, want):
    """Settings.ao_coarsest: resolution 'auto' picks nothing coarser (the ultra preset: half,
    never quarter, so it never marches coarser than high); a bad name is refused."""
    s = hb.Settings(ao_min_side=side, ao_coarsest=coarsest)
    assert s.for_size(width, height).resolution == want
    with pytest.raises(ValueError, match="ao_coarsest"):
        hb.Settings(ao_coarsest="eighth")


def test_ultra_never_marches_coarser_than_high():
    """At every image size the ultra preset's AO grid is at least as fine as high's, and
    from 1024 px on the shorter side it is the same (docs/accuracy-corpus.md)."""
    factor = {"full": 1, "half": 2, "quarter": 4}
    for side in (64, 256, 512, 1000, 1023, 1024, 1080, 2048, 2160, 4096):
        hi = hb.Settings.preset("high").for_size(side * 2, side).resolution
        ul = hb.Settings.preset("ultra").for_size(side * 2, side).resolution
        assert factor[ul] <= factor[hi], (side, ul, hi)
        assert (ul == hi) == (side >= 1024), (side, ul, hi)


@pytest.mark.parametrize("factor", [1, 2, 4])
@pytest.mark.parametrize("size", [1, 2, 3, 5, 7, 8, 94, 95, 97])
def test_ao_resolution_clip_puts_each_ao_texel_on_its_source_texel(size, factor):
    """raster_camera.ao_resolution_clip (the low-resolution peel's projection, PeelPass): the ray
    through AO texel i's centre is the ray through full-resolution texel factor*i's centre,
    along x and along y (NDC y up, rows down), on sides factor does and does not divide."""
    from hbao_wgpu.gpu.raster_camera import ao_resolution_clip

    low = -(-size // factor)
    sx, sy, ox, oy = ao_resolution_clip(size, size, factor)
    i = np.arange(low, dtype=np.float64)
    full = factor * i + 0.5  # downsample.wgsl's texel of each block, its centre
    assert (full < size).all()  # every sample point lies inside the image
    ndc_x, ndc_y = 2 * full / size - 1, 1 - 2 * full / size
    np.testing.assert_allclose((sx * ndc_x + ox + 1) / 2 * low, i + 0.5, rtol=0, atol=1e-9)
    np.testing.assert_allclose((1 - (sy * ndc_y + oy)) / 2 * low, i + 0.5, rtol=0, atol=1e-9)
    if factor == 1:
        assert (sx, sy, ox, oy) == (1.0, 1.0, 0.0, 0.0)


def test_camera_block_moves_only_the_rasteriser_rows():
    """camera_block with a factor changes proj_zo's x and y rows alone: the view, proj_zo's
    z and w rows (the depth the peel stores and tests) and proj_gl are the factor-1 block's."""
    from hbao_wgpu.gpu.raster_camera import camera_block

    cam = hb.Camera(eye=(1, 2, 3), target=(0, 0, 0), width=95, height=78)
    one, two = (np.frombuffer(camera_block(cam, None, f), np.float32).reshape(3, 4, 4) for f in (1, 2))
    np.testing.assert_array_equal(one[[0, 2]], two[[0, 2]])
    # column-major bytes: [col][row]; rows 2 and 3 (z, w) equal, rows 0 and 1 (x, y) moved
    np.testing.assert_array_equal(one[1][:, 2:], two[1][:, 2:])
    assert not np.array_equal(one[1][:, :2], two[1][:, :2])


def test_layer_probe_gives_layer_one_the_frames_depth():
    """params.probe_overrides: the probe marches probe_settings' 4 steps, but its layer-1
    objects must be as deep as the frame's march makes them (STEP_LAYER of the frame's
    step), or the probe measures another estimator and 'auto' picks one layer where two
    pay (the corpus run at 73d26ef).  For every accepted step count, the least depth in
    units of the radius is the same for the probe and for the frame."""
    from hbao_wgpu.params import STEP_LAYER, probe_overrides, probe_settings
    from hbao_wgpu.settings import SETTINGS_RANGE

    lo, hi = SETTINGS_RANGE["steps"]
    for steps in range(int(lo), int(hi) + 1):
        s = hb.Settings(steps=steps, layers="auto")
        probe_step = 1.0 / probe_settings(s).steps  # march steps in units of the radius
        assert probe_overrides(s)["STEP_DEEP"] * probe_step == pytest.approx(STEP_LAYER / steps), steps
