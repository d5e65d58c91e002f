"""Issue 24: shader rules no compiler checks but every GPU relies on: screen-space
derivatives in uniform control flow (before any discard of a fragment shader), and
flat attributes that need no provoking vertex."""

from __future__ import annotations

import re

import pytest

from hbao_wgpu.gpu.shaders import shader_dir, shader_source

DERIVATIVE = re.compile(r"\b(dpdx|dpdy|fwidth)(Coarse|Fine)?\s*\(|\btextureSample(Bias)?\s*\(")
FUNCTION = re.compile(r"\bfn\s+(\w+)\s*\(")


def _functions(src: str) -> dict[str, str]:
    """{name: body} of every function in `src` (bodies found by brace matching)."""
    out = {}
    for m in FUNCTION.finditer(src):
        start = src.index("{", m.end())
        depth, i = 0, start
        while True:
            depth += {"{": 1, "}": -1}.get(src[i], 0)
            if depth == 0:
                break
            i += 1
        out[m.group(1)] = src[start : i + 1]
    return out


def _uses_derivatives(funcs: dict[str, str]) -> set[str]:
    """The functions that take a derivative themselves or through a function they call."""
    uses = {name for name, body in funcs.items() if DERIVATIVE.search(body)}
    while True:
        more = {n for n, b in funcs.items() if n not in uses and any(re.search(rf"\b{u}\s*\(", b) for u in uses)}
        if not more:
            return uses
        uses |= more


def _fragment_shaders() -> list[str]:
    names = sorted(p.name[: -len(".wgsl")] for p in shader_dir().iterdir() if p.name.endswith(".wgsl"))
    return [n for n in names if "@fragment" in (shader_dir() / f"{n}.wgsl").read_text()]


@pytest.mark.parametrize("shader", _fragment_shaders())
def test_derivatives_come_before_any_discard(shader):
    """In each fragment entry point, no derivative (nor a call that takes one) follows a
    discard: next to a discarded fragment its value is undefined on GPUs."""
    src = re.sub(r"//[^\n]*", "", shader_source(shader))  # comments may name a discard
    funcs = _functions(src)
    uses = _uses_derivatives(funcs)
    entries = re.findall(r"@fragment\s+fn\s+(\w+)", src)
    assert entries
    for entry in entries:
        body = funcs[entry]
        cut = body.find("discard;")
        if cut < 0:
            continue
        after = body[cut:]
        late = [u for u in uses if re.search(rf"\b{u}\s*\(", after)] + DERIVATIVE.findall(after)
        assert not late, f"{shader}.wgsl {entry}: {late} after a discard"


def test_the_rule_finds_a_derivative_after_a_discard():
    """The check above sees through a call: a helper taking dpdx, called after discard."""
    src = "fn n(p: vec3f) -> vec3f { return dpdx(p); }\n@fragment fn fs() { if x { discard; } let a = n(p); }"
    funcs = _functions(src)
    assert "n" in _uses_derivatives(funcs)
    assert re.search(r"\bn\s*\(", funcs["fs"][funcs["fs"].find("discard") :])


def test_flat_attributes_need_no_provoking_vertex():
    """Every flat attribute is `flat, either`: plain `flat` is `flat, first`, which GL does
    not honour and WebGPU's compatibility mode rejects; `either` is right only because
    the attribute is equal on a triangle's three vertices (hbao_wgpu/facing.py)."""
    for path in sorted(shader_dir().iterdir()):
        if path.name.endswith(".wgsl"):
            for m in re.finditer(r"@interpolate\(\s*flat\s*(,\s*(\w+)\s*)?\)", path.read_text()):
                assert m.group(2) == "either", f"{path.name}: {m.group(0)}"
