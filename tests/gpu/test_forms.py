"""Renderer(forms=...): the HBAO march's loop forms by adapter kind.  'cpu' (the forms
lavapipe runs fastest, with tile lists) and 'gpu' (one step loop, one sample a step,
over the whole image) march the same samples in the same order, so the AO is the same:
bit for bit where samples snap to texel centres."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer

CASES = {
    "defaults": hb.Settings(),
    "steps16": hb.Settings(steps=16),
    "steps32_bilateral": hb.Settings(steps=32, blur="bilateral"),
    "leaving_the_image": hb.Settings(steps=13, radius=3.0, max_radius_px=200.0, resolution="full"),
    "no_snap": hb.Settings(steps=5, snap=False),
    "depth_mips": hb.Settings(depth_mips=True, resolution="full"),
    "gtao_quarter": hb.Settings(estimator="gtao", resolution="quarter"),
    "two_layers": hb.Settings(layers=2),
    "gtao_two_layers": hb.Settings(estimator="gtao", layers=2),
}

_forms = {}


def _both(renderer):
    if not _forms:
        for f in ("cpu", "gpu"):
            _forms[f] = renderer if renderer.forms == f else Renderer(renderer.device, reads=renderer.reads, forms=f)
    return _forms


@pytest.mark.parametrize("case", CASES)
def test_the_forms_give_the_same_ao(renderer, case):
    forms = _both(renderer)
    cam = hb.demo_camera(72, 56)
    s = CASES[case]
    cpu, gpu = (forms[f].render(hb.demo_scene(), cam, s, intermediates=True) for f in ("cpu", "gpu"))
    assert (cpu.raw_ao < 0.99).mean() > 0.05, "the case must show occlusion to mean anything"
    if s.snap:
        np.testing.assert_array_equal(gpu.raw_ao, cpu.raw_ao)
        np.testing.assert_array_equal(gpu.ao, cpu.ao)
    else:
        # unsnapped, the sample point itself places the ray and the compiler may round it
        # an ulp apart between loop forms (as in test_march.py::test_loop_forms_agree)
        assert np.abs(gpu.raw_ao - cpu.raw_ao).max() < 1e-6


def test_the_forms_compile_what_they_say(renderer):
    forms = _both(renderer)
    cam = hb.demo_camera(48, 40)
    for f, r in forms.items():
        r.render(hb.demo_scene(), cam, hb.Settings())
        hbao = [c for (shader, _), (_, c) in r.compiled.items() if shader == "hbao"]
        assert hbao, f
        assert all((c.get("PAIR_LOADS", 1) == 0) == (f == "gpu") for c in hbao), (f, hbao)
        assert r.tiles == (f == "cpu")


def test_auto_forms_follow_the_adapter_and_bad_forms_are_refused(renderer):
    cpu = renderer.adapter_info.get("adapter_type") == "CPU"
    assert Renderer(renderer.device).forms == ("cpu" if cpu else "gpu")
    with pytest.raises(ValueError, match="forms must be one of 'auto', 'cpu', 'gpu', not 'fast'"):
        Renderer(renderer.device, forms="fast")
