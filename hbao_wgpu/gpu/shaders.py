"""WGSL sources: found in the installed package (hbao_wgpu/wgsl) or in a source
checkout's top-level wgsl/ folder, with `#include "name.wgsl"` lines resolved.

A shader names what it needs with an include line of its own; each file is
included once per shader (later includes of it are dropped).  `params.wgsl` is
generated from the NumPy dtype of the constants block (hbao_wgpu/params.py), so
the field list is written once.

`#include "bindings.wgsl"` gives the binding lines of the shader's pass, generated
from the pass's declaration (gpu/passes/base.py, Pass.bindings), so each binding is
written once.

`#include "reads.wgsl"` is one of two files, picked per renderer (`reads`, see
Renderer): reads_sampled.wgsl (textureLoad of sampled textures) or reads_storage.wgsl
(read-only storage textures), the same functions on either binding type.
"""

from __future__ import annotations

import importlib.resources
import re
from functools import cache

from ..params import params_wgsl

GENERATED = {"params.wgsl": params_wgsl}
# shader -> its passes' binding lines (gpu/passes/base.py: Pass.bindings), what its
# `#include "bindings.wgsl"` gives; filled as the pass classes are defined
_BINDINGS: dict[str, str] = {}
READS = ("sampled", "storage")  # Renderer(reads=...): which file "reads.wgsl" is
_INCLUDE = re.compile(r'^#include "([A-Za-z0-9_.]+)"\s*$', re.MULTILINE)


def shader_dir():
    """The shader folder: the installed package's, else the source checkout's."""
    packaged = importlib.resources.files("hbao_wgpu") / "wgsl"
    if packaged.is_dir():
        return packaged
    return importlib.resources.files("hbao_wgpu").joinpath("..", "wgsl")


def _file(name: str) -> str:
    if name in GENERATED:
        return GENERATED[name]()
    path = shader_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"WGSL file {name!r} not found in {shader_dir()}")
    return path.read_text()


def register_bindings(shader: str, group: int, bindings: tuple) -> None:
    """Make `bindings` (gpu/passes/base.py Binding) the lines `#include "bindings.wgsl"`
    gives in `shader` and in what it includes, in bind group `group`; and
    `#include "<shader>_bindings.wgsl"` give them anywhere (a tool's kernel on a pass's layouts)."""
    lines = "".join(b.wgsl(group, i) + "\n" for i, b in enumerate(bindings))
    if _BINDINGS.get(shader, lines) != lines:
        raise ValueError(f"shader {shader!r} has two different binding declarations")
    _BINDINGS[shader] = lines


def _bindings(shader: str) -> str:
    if shader not in _BINDINGS:
        raise ValueError(f"shader {shader!r} includes bindings.wgsl but no pass declares its bindings")
    return _BINDINGS[shader]


def _expand(name: str, seen: set, reads: str, top: str) -> str:
    if name == "reads.wgsl":
        name = f"reads_{reads}.wgsl"
    if name in seen:
        return ""
    seen.add(name)
    if name == "bindings.wgsl":
        return _bindings(top)
    if name.endswith("_bindings.wgsl"):
        return _bindings(name[: -len("_bindings.wgsl")])
    return _INCLUDE.sub(lambda m: _expand(m.group(1), seen, reads, top), _file(name))


@cache
def shader_source(name: str, reads: str = "sampled") -> str:
    """The WGSL source of `name` (e.g. "hbao") with its includes expanded, its texture
    reads as `reads` ('sampled' or 'storage') make them."""
    if reads not in READS:
        raise ValueError(f"reads must be one of {', '.join(map(repr, READS))}, not {reads!r}")
    return _expand(f"{name}.wgsl", set(), reads, name)
