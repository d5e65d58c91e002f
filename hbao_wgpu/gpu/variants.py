"""Every pipeline variant a Renderer builds, as it builds it: the WGSL source and the
create_*_pipeline descriptor (override constants, entry points, bind-group layouts,
vertex buffers, attachment formats), for checking the shaders with another WebGPU
implementation (tests/tint: Dawn's Tint compiler).

The variants are not listed by hand: `renderer_variants` drives the Renderer's own
entry points (render, render_gbuffer_input, encode_ao; tiles on and off) over a grid
of small scenes that takes every branch of the pass list and every structural
override constant (estimator, layer count, loop form, resolution, depth MIPs,
encoding, blur kind, projection kind, input kind, export format), on a device of its
own that records what the Renderer asks it to create.  `dump` writes the variants as
files for tests/tint/check_wgsl.mjs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from pathlib import Path

import numpy as np
import wgpu

from ..camera import Camera
from ..scene import demo_camera, demo_scene
from ..settings import ESTIMATORS, RESOLUTIONS, Settings
from .device import request_device
from .external import DEPTH_FORMATS, OUT_FORMATS
from .renderer import Renderer

SIZE = 16  # pixels per side of every scene: the pipelines, not the picture, are the point
#: Settings.steps of the grid: 6 marches the masked loop where the estimator unrolls
#: (params.UNROLL_STEPS 8 and 7 with one layer), 9 the pairs with a break, odd.
GRID_STEPS = (6, 9)
#: One-axis changes from the defaults (mesh input, tiles on), beyond the grid.
EXTRA_SETTINGS: tuple[dict, ...] = (
    dict(depth_mips=True),
    dict(depth_mips=True, layers=2),
    dict(depth_mips=True, estimator="gtao", resolution="half"),
    dict(depth_encoding="linear"),
    dict(depth_encoding="linear", layers=2, resolution="quarter"),
    dict(noise="none"),
    dict(noise="white"),
    dict(rotate=False),
    dict(jitter=False),
    dict(snap=False),
    dict(attenuation=False),
    dict(attenuation=False, estimator="gtao", layers=2),
    dict(blur="none"),
    dict(blur="gaussian", blur_passes=1),
    dict(blur="gaussian_wide", blur_passes=5),
    dict(blur="bilateral"),
    dict(blur="bilateral", blur_passes=64, resolution="half"),
    dict(directions=4, steps=1),
    dict(directions=64, steps=64),
    dict(directions=64, steps=64, estimator="gtao", layers=2),
    dict(guard_band=1.0, resolution="quarter"),
)


@dataclasses.dataclass(frozen=True)
class Variant:
    """One pipeline as the Renderer created it: `kind` 'compute' or 'render', its WGSL
    `source` (module label `shader`) and `descriptor`, the create_*_pipeline
    descriptor in WebGPU's JavaScript form (camelCase keys; `layout` the bind-group
    layouts' entries, group by group; each stage's `module` left out: it is `source`);
    `reads`: the Renderer read kinds that build it."""

    name: str
    shader: str
    source: str
    kind: str
    descriptor: dict
    reads: tuple

    @property
    def constants(self) -> dict:
        """The override constants (the same in every stage the pipeline has)."""
        return dict(self.descriptor["compute" if self.kind == "compute" else "vertex"].get("constants", {}))

    def manifest(self, file: str) -> dict:
        """The variant's entry in dump's variants.json (the WGSL source in `file`)."""
        return {"name": self.name, "shader": self.shader, "kind": self.kind, "reads": list(self.reads),
                "file": file, "descriptor": self.descriptor}  # fmt: skip


def _camel(key: str) -> str:
    head, *rest = key.split("_")
    return head + "".join(w.title() for w in rest)


class _Record:
    """While open, records what `device` is asked to create (shader modules, bind-group
    and pipeline layouts, compute and render pipelines) and forwards every call."""

    NAMES = ("create_shader_module", "create_bind_group_layout", "create_pipeline_layout",
             "create_compute_pipeline", "create_render_pipeline")  # fmt: skip

    def __init__(self, device):
        self.device = device
        self.made: dict[int, tuple] = {}  # id(object) -> (object, what it was made from): ids stay unique
        self.pipelines: list[tuple[str, dict]] = []

    def __enter__(self):
        for name in self.NAMES:
            setattr(self.device, name, self._wrap(name, getattr(self.device, name)))
        return self

    def __exit__(self, *exc):
        for name in self.NAMES:
            delattr(self.device, name)  # the class's method again

    def _wrap(self, name, create):
        def call(*args, **kw):
            obj = create(*args, **kw)
            if name.endswith("_pipeline"):
                self.pipelines.append((name.split("_")[1], kw))
            else:
                self.made[id(obj)] = (obj, kw)
            return obj

        return call

    def js(self, value):
        """A descriptor value in WebGPU's JavaScript form (layout objects as their entries)."""
        if isinstance(value, dict):
            return {
                _camel(k): dict(v) if k == "constants" else self.js(v)  # constants keep the shader's names
                for k, v in value.items()
                if k not in ("label", "module")
            }
        if isinstance(value, (list, tuple)):
            return [self.js(v) for v in value]
        if id(value) in self.made:
            kw = self.made[id(value)][1]
            if "bind_group_layouts" in kw:
                return [self.js(self.made[id(g)][1]["entries"]) for g in kw["bind_group_layouts"]]
        if isinstance(value, int) and not isinstance(value, bool):
            return int(value)  # a flag (visibility) as its number
        return value

    def variants(self, reads: str) -> list[Variant]:
        out: dict[str, Variant] = {}
        for kind, kw in self.pipelines:
            stage = kw["compute" if kind == "compute" else "vertex"]
            module = self.made[id(stage["module"])][1]
            source, shader = module["code"], module.get("label", "")
            descriptor = self.js(kw)
            key = json.dumps([source, descriptor], sort_keys=True)
            name = f"{shader}-{hashlib.sha1(key.encode()).hexdigest()[:10]}"
            out[name] = Variant(name, shader, source, kind, descriptor, (reads,))
        return [out[k] for k in sorted(out)]


def _gbuffer_inputs(renderer: Renderer, mesh, cam: Camera, encoding: str, cache: dict) -> tuple:
    """(normals, depth, depth2) of the demo scene in `encoding`, background as
    ao_from_gbuffer takes it: zero normals, and for the depth alone the clear value
    (kept in `cache`)."""
    key = (cam.ortho, encoding)
    if key not in cache:
        cache[key] = _render_inputs(renderer, mesh, cam, encoding)
    return cache[key]


def _render_inputs(renderer: Renderer, mesh, cam: Camera, encoding: str) -> tuple:
    s = Settings(depth_encoding=encoding, layers=2)
    res = renderer.render(mesh, cam, s, intermediates=True)
    g, g2 = res.gbuffer, res.gbuffer2
    assert g is not None and g2 is not None  # intermediates with layers=2 at full resolution
    clear = 1.0 if encoding == "ogl" else 0.0
    depth = np.where(np.any(g[..., :3] != 0, axis=-1), g[..., 3], clear).astype(np.float32)
    depth2 = np.where(np.any(g2[..., :3] != 0, axis=-1), g2[..., 3], clear).astype(np.float32)
    return np.ascontiguousarray(g[..., :3]), depth, depth2


def _texture(device, a: np.ndarray | None, fmt: str, usage: int):
    """A texture of format `fmt`: holding `a` (a float32 array), or (None) cleared as a
    depth attachment to 1.0, a WebGPU forward-Z depth buffer's background."""
    tu = wgpu.TextureUsage
    if a is None:
        tex = device.create_texture(size=(SIZE, SIZE, 1), format=fmt, usage=usage | tu.RENDER_ATTACHMENT)
        enc = device.create_command_encoder()
        att = {"view": tex.create_view(), "depth_clear_value": 1.0, "depth_load_op": "clear", "depth_store_op": "store"}
        enc.begin_render_pass(color_attachments=[], depth_stencil_attachment=att).end()
        device.queue.submit([enc.finish()])
        return tex
    tex = device.create_texture(size=(SIZE, SIZE, 1), format=fmt, usage=usage | tu.COPY_DST)
    data = np.ascontiguousarray(a, np.float32)
    device.queue.write_texture({"texture": tex}, data, {"bytes_per_row": data.nbytes // SIZE}, (SIZE, SIZE, 1))
    return tex


def scenario_calls(renderer: Renderer):
    """The calls that build every variant, each a (label, thunk) pair: run in order,
    each makes the pipelines its settings and input need."""
    mesh = renderer.upload(demo_scene())  # once: every render draws the same GpuMesh
    cam = demo_camera(SIZE, SIZE)
    ortho = dataclasses.replace(cam, ortho=(2.5, 2.5))
    calls, inputs = [], {}  # type: ignore[var-annotated]

    def render(settings: dict, camera=cam, tiles=True):
        def run():
            renderer.tiles = tiles
            try:
                renderer.render(mesh, camera, Settings(**settings))
            finally:
                renderer.tiles = True

        calls.append((f"render {settings} tiles={tiles} ortho={camera.ortho is not None}", run))

    grid = itertools.product(ESTIMATORS, (1, 2, "auto"), GRID_STEPS, RESOLUTIONS, (True, False))
    for est, layers, steps, res, tiles in grid:
        render(dict(estimator=est, layers=layers, steps=steps, resolution=res), tiles=tiles)
    for extra in EXTRA_SETTINGS:
        render(extra)
    for extra in (dict(), dict(layers=2, resolution="half"), dict(estimator="gtao", resolution="quarter")):
        render(extra, ortho)

    def given(encoding: str, with_normals: bool, layers: int, camera=cam, resolution="full"):
        def run():
            n, d, d2 = _gbuffer_inputs(renderer, mesh, camera, encoding, inputs)
            s = Settings(depth_encoding=encoding, layers=layers, resolution=resolution)
            renderer.render_gbuffer_input(n if with_normals else None, d, camera, s, depth2=d2 if layers == 2 else None)

        calls.append((f"gbuffer {encoding} normals={with_normals} layers={layers} ortho={camera.ortho}", run))

    for encoding, with_normals, layers in itertools.product(("ogl", "linear"), (True, False), (1, 2)):
        given(encoding, with_normals, layers)
    given("linear", False, 2, ortho, "half")

    def texture(kind: str, with_normals: bool, layers: int, out_format="r32float", camera=cam, resolution="full"):
        def run():
            d = renderer.device
            tu = wgpu.TextureUsage
            _, depth, depth2 = _gbuffer_inputs(renderer, mesh, camera, "linear", inputs)
            n = np.zeros((SIZE, SIZE, 4), np.float32)
            n[..., 2] = 1.0
            fmt = DEPTH_FORMATS[kind][0]
            dtex = _texture(d, None if kind == "webgpu" else depth, fmt, tu.TEXTURE_BINDING)
            d2tex = _texture(d, None if kind == "webgpu" else depth2, fmt, tu.TEXTURE_BINDING) if layers == 2 else None
            ntex = _texture(d, n, "rgba32float", tu.TEXTURE_BINDING) if with_normals else None
            out = d.create_texture(size=(SIZE, SIZE, 1), format=out_format, usage=tu.STORAGE_BINDING)
            s = Settings(layers=layers, resolution=resolution)
            renderer.encode_ao(None, dtex, camera, out, normals=ntex, settings=s, depth_kind=kind, depth2=d2tex)

        calls.append((f"encode_ao {kind} normals={with_normals} layers={layers} out={out_format}", run))

    for kind, with_normals, layers in itertools.product(DEPTH_FORMATS, (True, False), (1, 2)):
        texture(kind, with_normals, layers)
    for fmt in OUT_FORMATS:
        texture("linear", True, 1, fmt)
    texture("linear", False, 2, "rgba8unorm", ortho, "quarter")

    # the other shader forms (Renderer(forms=...)): their march loops, each estimator and layer count
    other = Renderer(device=renderer.device, reads=renderer.reads, forms="gpu" if renderer.forms == "cpu" else "cpu")
    other_mesh = other.upload(demo_scene())
    for extra in (dict(), dict(steps=16), dict(estimator="gtao"), dict(layers=2), dict(estimator="gtao", layers=2)):

        def run_other(extra=extra):
            other.render(other_mesh, cam, Settings(**extra))

        calls.append((f"render {extra} forms={other.forms}", run_other))
    return calls


def renderer_variants(reads: str, adapter=None) -> list[Variant]:
    """The variants a Renderer of read kind `reads` builds over scenario_calls' scenes, one
    per (source, descriptor), in a stable order: recorded on a device of its own (on
    `adapter`, default the one request_device picks) as the Renderer creates them."""
    device = request_device(adapter)
    with _Record(device) as record:
        renderer = Renderer(device=device, reads=reads)
        for _label, run in scenario_calls(renderer):
            run()
    return record.variants(renderer.reads)


def merge(*lists: list[Variant]) -> list[Variant]:
    """Variants of several renderers (read kinds) as one list: one entry per name, with
    the read kinds that build it."""
    by_name: dict[str, Variant] = {}
    for v in itertools.chain(*lists):
        old = by_name.get(v.name)
        by_name[v.name] = v if old is None else dataclasses.replace(old, reads=tuple(sorted({*old.reads, *v.reads})))
    return [by_name[k] for k in sorted(by_name)]


def dump(variants: list[Variant], folder) -> Path:
    """Write each variant's source (one file per distinct source, `<sha1>.wgsl`) and
    variants.json (Variant.manifest per variant) into `folder`; returns the JSON's path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for v in variants:
        file = f"{hashlib.sha1(v.source.encode()).hexdigest()[:16]}.wgsl"
        (folder / file).write_text(v.source)
        entries.append(v.manifest(file))
    path = folder / "variants.json"
    path.write_text(json.dumps(entries, indent=1))
    return path
