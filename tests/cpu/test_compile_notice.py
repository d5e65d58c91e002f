"""`hbao-wgpu render` says on stderr when its first render pauses to compile shaders
(cli.compile_notice), and says nothing for a quick render or a warm renderer's slow one."""

from __future__ import annotations

import io
import time

from hbao_wgpu.cli import compile_notice


class FakeRenderer:
    def __init__(self, builds: int = 0):
        self.pipeline_builds = builds


def _run(r, seconds: float, builds: int) -> str:
    out = io.StringIO()
    with compile_notice(r, after_s=0.05, stream=out):
        time.sleep(seconds)
        r.pipeline_builds += builds
    return out.getvalue()


def test_a_new_renderer_that_takes_long_says_so():
    said = _run(FakeRenderer(), 0.3, 5)
    assert said.startswith("hbao-wgpu: compiling shaders") and "5 pipelines compiled; done in" in said


def test_a_quick_first_render_says_nothing():
    assert _run(FakeRenderer(), 0.0, 5) == ""


def test_a_warm_renderers_slow_render_says_nothing():
    assert _run(FakeRenderer(builds=8), 0.3, 0) == ""


def test_a_warm_renderer_that_builds_new_pipelines_says_so():
    r = FakeRenderer(builds=8)
    out = io.StringIO()
    with compile_notice(r, after_s=0.05, stream=out):
        r.pipeline_builds += 2  # a new setting's pipelines, built before the notice looks
        time.sleep(0.3)
    assert "2 pipelines compiled" in out.getvalue()
