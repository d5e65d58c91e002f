"""The frame graph (hbao_wgpu/gpu/graph.py) and the declared bindings (gpu/passes/base.py):
the order of a frame's passes follows from what each reads and writes, and each
binding is written once, in its pass's declaration."""

from __future__ import annotations

import re
from types import SimpleNamespace

import pytest

from hbao_wgpu.gpu import graph as graph_module
from hbao_wgpu.gpu import passes, shaders
from hbao_wgpu.gpu.graph import FrameGraph
from hbao_wgpu.gpu.shaders import shader_dir, shader_source


class Fake:
    def __init__(self, name, reads=(), writes=(), runs=True):
        self.name, self.reads, self.writes, self._runs = name, tuple(reads), tuple(writes), runs

    def runs(self, frame):
        return self._runs

    def writes_for(self, frame):
        return self.writes

    def output(self, frame, name):
        return f"{self.name}:{name}"

    def encode(self, enc, frame, pipes, res, ts):
        enc.append((self.name, ts))


def frame(factor=2):
    return SimpleNamespace(targets=SimpleNamespace(factor=factor))


def names(ps):
    return [p.name for p in ps]


def test_readers_follow_writers_whatever_the_declaration_order():
    g = FrameGraph([Fake("blur", ["ao_low"], ["ao_low"]), Fake("up", ["ao_low"], ["ao"]), Fake("hbao", [], ["ao_low"])])
    assert names(g.order(frame())) == ["hbao", "blur", "up"]


def test_independent_passes_keep_their_declaration_order():
    g = FrameGraph([Fake("b", [], ["x"]), Fake("a", [], ["y"]), Fake("c", ["x", "y"], ["z"])])
    assert names(g.order(frame())) == ["b", "a", "c"]


def test_a_pass_that_does_not_run_leaves_the_order_and_the_source():
    g = FrameGraph(
        [Fake("hbao", [], ["ao_low"]), Fake("blur", ["ao_low"], ["ao_low"], runs=False), Fake("up", ["ao_low"], ["ao"])]
    )
    f = frame()
    assert names(g.order(f)) == ["hbao", "up"]
    assert g.source(f, g["up"], "ao_low") == "hbao:ao_low"
    assert g.source(f, None, "ao") == "up:ao"


def test_the_source_is_the_last_writer_before_the_reader():
    g = FrameGraph([Fake("hbao", [], ["ao_low"]), Fake("blur", ["ao_low"], ["ao_low"]), Fake("up", ["ao_low"], ["ao"])])
    assert g.source(frame(), g["up"], "ao_low") == "blur:ao_low"
    with pytest.raises(ValueError, match="writes 'ao'"):
        g.source(frame(), g["up"], "ao")


def test_at_full_resolution_the_low_resources_are_the_full_ones():
    # no downsample at factor 1: a reader of view_z_low follows the writer of view_z
    g = FrameGraph([Fake("mips", ["view_z_low"], ["mips"]), Fake("gbuffer", [], ["view_z"])])
    assert names(g.order(frame(1))) == ["gbuffer", "mips"]
    g = FrameGraph([Fake("hbao", [], ["ao_low"]), Fake("export", ["ao"], ["out"])])
    assert g.source(frame(1), g["export"], "ao") == "hbao:ao_low"
    assert set(graph_module.FULL_RESOLUTION_ALIASES) == {"view_z_low", "layer2_view_z_low", "ao"}


def test_encoding_stops_after_until_and_resumes_past_what_is_done():
    """Renderer layers='auto': the passes up to the probe, then the rest in the slots after."""
    g = FrameGraph([Fake("a", [], ["x"]), Fake("probe", ["x"], ["n"]), Fake("b", ["n"], ["y"])])
    enc: list = []
    first = g.encode(enc, frame(), None, None, slot=lambda i: i, until="probe")
    rest = g.encode(enc, frame(), None, None, slot=lambda i: i, done=first)
    assert names(first) == ["a", "probe"] and names(rest) == ["b"]
    assert enc == [("a", 0), ("probe", 1), ("b", 2)]
    untimed: list = []
    g.encode(untimed, frame(), None, None)
    assert untimed == [("a", None), ("probe", None), ("b", None)]


def test_two_writers_and_cycles_are_refused():
    with pytest.raises(ValueError, match="two writers"):
        FrameGraph([Fake("a", [], ["x"]), Fake("b", [], ["x"])]).order(frame())
    with pytest.raises(ValueError, match="depend on each other"):
        FrameGraph([Fake("a", ["y"], ["x"]), Fake("b", ["x"], ["y"])]).order(frame())
    with pytest.raises(ValueError, match="two passes of one name"):
        FrameGraph([Fake("a"), Fake("a")])


def test_no_shader_file_writes_a_binding_line():
    """Every @group/@binding line comes from a pass's declaration (#include "bindings.wgsl")."""
    root = shader_dir()
    offenders = [f.name for f in root.iterdir() if f.name.endswith(".wgsl") and "@group(" in f.read_text()]
    assert offenders == []


def pass_classes():
    seen, todo = [], [passes.Pass]
    while todo:
        cls = todo.pop()
        for sub in cls.__subclasses__():
            seen.append(sub)
            todo.append(sub)
    return [c for c in seen if c.shader_bindings()]


@pytest.mark.parametrize("reads", ["sampled", "storage"])
def test_each_shader_declares_what_its_pass_declares(reads):
    """The expanded source of each pass's shader holds its declared bindings, in order, and
    no other binding of its group."""
    checked = 0
    for cls in pass_classes():
        group = 0 if cls.group0 is None else 1
        for shader, bindings in cls.shader_bindings().items():
            src = shader_source(shader, reads)
            found = re.findall(rf"@group\({group}\) @binding\((\d+)\) var(?:<[^>]*>)? (\w+)", src)
            assert found == [(str(i), b.name) for i, b in enumerate(bindings)], shader
            checked += 1
    assert checked >= 17  # every pass shader, export and layer pair formats included


def test_a_shader_without_a_declaration_is_an_error():
    with pytest.raises(ValueError, match="no pass declares"):
        shaders._bindings("no_such_shader")
    with pytest.raises(ValueError, match="two different binding declarations"):
        shaders.register_bindings("hbao", 1, passes.HbaoPass.bindings[:2])
