"""Settings.depth_mips: the view-z MIP chain (wgsl/depth_mips.wgsl) and the march's level
choice (wgsl/depth_mips_read.wgsl), against the twin; the chain and the level rule on
their own; and nothing of it when the setting is off."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.params import DEPTH_MIP_LEVELS, hbao_constants
from hbao_wgpu.validation import twin

from helpers import TOL, twin_inputs

# radius 4 on the demo scene at 61 x 45 projects to 20-60 AO texels, so levels 0-2
# are all read (a smaller radius stays under 16 texels: level 0 only, nothing tested)
MIPS = dict(depth_mips=True, radius=4.0, max_radius_px=256.0, blur="none")


@pytest.mark.parametrize("kw", [dict(), dict(estimator="gtao"), dict(resolution="half"), dict(directions=16, steps=12)])
def test_gpu_matches_twin_with_depth_mips(renderer, compare, kw):
    """The chain (fixed texel of each 2x2 block) and the level per sample are mirrored
    exactly, so the GPU-vs-twin tolerances hold unchanged (TOL, tests/helpers.py); the
    coarse levels must change the AO, or the comparison would test level 0 only."""
    cam = hb.demo_camera(61, 45)
    s = hb.Settings(**MIPS, **kw)
    res = renderer.render(hb.demo_scene(), cam, s, intermediates=True)
    assert [n for n in res.passes if n.startswith("depth_mips")] == [f"depth_mips_{i}" for i in range(1, 5)]
    off = renderer.render(hb.demo_scene(), cam, s.replace(depth_mips=False), intermediates=True)
    assert np.abs(res.raw_ao - off.raw_ao).mean() > 1e-4, "the coarse levels must be read"
    p, noise = twin_inputs(cam, s)
    compare(res.raw_ao, twin.hbao(res.gbuffer, noise, p, s), *TOL[s.estimator], what=f"{kw} depth_mips")


def test_chain_levels_are_fixed_texels_of_level_0():
    """Level l texel i is level-0 texel i * 2^l (a real surface point, background stays
    0); level 0 is padded with zeros to a multiple of 2^DEPTH_MIP_LEVELS."""
    rng = np.random.default_rng(3)
    z = -rng.uniform(1, 9, (37, 53)).astype(np.float32)
    z[rng.random(z.shape) < 0.2] = 0.0
    chain = twin.depth_mips(z)
    assert len(chain) == DEPTH_MIP_LEVELS + 1 and chain[0].shape == (48, 64)
    for lvl, level in enumerate(chain):
        assert level.shape == (48 >> lvl, 64 >> lvl)
        np.testing.assert_array_equal(level, chain[0][:: 2**lvl, :: 2**lvl])
    assert set(np.unique(chain[2])) <= set(np.unique(z)) | {0.0}


@pytest.mark.parametrize(
    "offset, level", [(0.0, 0), (0.5, 0), (15.99, 0), (16.0, 1), (31.99, 1), (32.0, 2), (64.0, 3), (128.0, 4), (5e3, 4)]
)
def test_level_from_the_larger_axis_offset(offset, level):
    """l = floor(log2(offset)) - 3, clamped to [0, 4]; the texel is rounded down to the level's grid."""
    off = np.array([offset], np.float32)
    iy, ix, lvl = twin.sample_texel(-off / 2, off, np.array([77.0]), np.array([45.0]), 100, 100)
    assert lvl[0] == level
    assert ix[0] == (77 >> level) << level and iy[0] == (45 >> level) << level


def test_off_builds_and_binds_nothing_of_it(renderer):
    """depth_mips off: no chain pass, no chain texture, and the HBAO pipelines keep their
    constants (the golden outputs, tests/gpu/test_golden.py, stay bit for bit)."""
    r = Renderer(renderer.device)
    cam = hb.demo_camera(32, 24)
    res = r.render(hb.demo_scene(), cam, hb.Settings())
    assert not any(n.startswith("depth_mips") for n in res.passes)
    assert all(t._depth_mips is None for _, t in r.resources.targets.items())
    assert "DEPTH_MIPS" not in hbao_constants(hb.Settings(resolution="full"), 64)
    assert hbao_constants(hb.Settings(resolution="full", depth_mips=True), 64)["DEPTH_MIPS"] == 1


@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
def test_two_layers_read_under_the_level_texel(renderer, compare, estimator):
    """With two layers the layer-2 view z is read under the same (level) texel as layer
    1's, so both points of a sample lie on one ray; GPU and twin agree within TOL (GTAO's
    two-layer bound, "gtao2": its bins go through acos)."""
    cam = hb.demo_camera(61, 45)
    s = hb.Settings(**MIPS, estimator=estimator, layers=2)
    res = renderer.render(hb.demo_scene(), cam, s, intermediates=True)
    p, noise = twin_inputs(cam, s)
    raw = twin.hbao(res.gbuffer, noise, p, s, res.gbuffer2)
    compare(
        res.raw_ao, raw, *TOL["gtao2" if estimator == "gtao" else "hbao"], what=f"{estimator} two layers, depth_mips"
    )
    fine = twin.hbao(res.gbuffer, noise, p, s.replace(depth_mips=False), res.gbuffer2)
    assert np.abs(fine - raw).mean() > 1e-4, "the coarse levels must be read"
