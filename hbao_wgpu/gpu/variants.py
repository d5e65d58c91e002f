"""Every pipeline variant a Renderer builds: WGSL source, override constants, entry
points and (render pipelines) the vertex buffers and attachment formats, for checking
the shaders with another WebGPU implementation (tests/tint: Dawn's Tint compiler).

The variants are not listed by hand: `renderer_variants` drives the Renderer's own
entry points (render, render_gbuffer_input, encode_ao; tiles on and off) over a grid
of small scenes that takes every branch of the pass list and every structural
override constant (estimator, layer count, loop form, resolution, depth MIPs,
encoding, blur kind, projection kind, input kind, export format), and collects what
`Renderer.compiled` recorded after each call.  `dump` writes them as files for
tests/tint/check_wgsl.mjs.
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
from .external import DEPTH_FORMATS, OUT_FORMATS
from .passes import GBufferPass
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
    """One pipeline: `kind` 'compute' (entry point `entry`) or 'render' (entry points
    `entry` and `fragment`, `vertex_buffers` in WebGPU's JavaScript form, colour
    `targets` and `depth_format`), built from `source` with override `constants`;
    `reads`: the Renderer read kinds that build it."""

    name: str
    shader: str
    source: str
    constants: dict
    reads: tuple
    kind: str = "compute"
    entry: str = "main"
    fragment: str | None = None
    vertex_buffers: tuple = ()
    targets: tuple = ()
    depth_format: str | None = None

    def manifest(self, file: str) -> dict:
        """The variant's entry in dump's variants.json (the WGSL source in `file`)."""
        d = dataclasses.asdict(self)
        d.pop("source")
        return {**d, "file": file, "reads": list(self.reads)}


def _js_buffers(layouts: list) -> tuple:
    """wgpu-py vertex buffer layouts (snake_case) in WebGPU's JavaScript form."""
    camel = {"array_stride": "arrayStride", "step_mode": "stepMode", "shader_location": "shaderLocation"}

    def fix(d: dict) -> dict:
        return {camel.get(k, k): ([fix(a) for a in v] if k == "attributes" else v) for k, v in d.items()}

    return tuple(fix(b) for b in layouts)


def _render_state(renderer: Renderer) -> dict:
    """{shader: (vertex entry, fragment entry, vertex buffers, colour formats, depth format)}
    of the Renderer's render passes (the G-buffer pass and the peel), from the passes
    themselves and the attachments they draw into."""
    passes = [renderer.gbuffer_pass, *(p for p in renderer.ao_passes if isinstance(p, GBufferPass))]
    t = renderer.resources.targets_for(SIZE, SIZE, 1)
    out = {}
    for p in passes:
        *colour, depth = (tex.format for tex in p.targets(t))
        out[p.shader] = (p.vertex_entry, p.fragment_entry, _js_buffers(p.vertex_layouts()), tuple(colour), depth)
    return out


def _gbuffer_inputs(renderer: Renderer, cam: Camera, encoding: str, cache: dict) -> tuple:
    """(normals, depth, depth2) of the demo scene in `encoding`, background as
    ao_from_gbuffer takes it: zero normals, and for the depth alone the clear value
    (kept in `cache`)."""
    key = (cam.ortho, encoding)
    if key not in cache:
        cache[key] = _render_inputs(renderer, cam, encoding)
    return cache[key]


def _render_inputs(renderer: Renderer, cam: Camera, encoding: str) -> tuple:
    s = Settings(depth_encoding=encoding, layers=2)
    res = renderer.render(demo_scene(), cam, s, intermediates=True)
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
    each leaves its pipelines in renderer.compiled."""
    mesh = demo_scene()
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
            n, d, d2 = _gbuffer_inputs(renderer, camera, encoding, inputs)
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
            _, depth, depth2 = _gbuffer_inputs(renderer, camera, "linear", inputs)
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
    return calls


def renderer_variants(renderer: Renderer) -> list[Variant]:
    """The variants `renderer` builds over scenario_calls' scenes (its read kind), one per
    (source, constants), in a stable order."""
    seen: dict = {}
    for _label, run in scenario_calls(renderer):
        run()
        for (shader, _), (source, constants) in renderer.compiled.items():
            seen[(shader, source, tuple(sorted(constants.items())))] = dict(constants)
    render = _render_state(renderer)
    out = []
    for (shader, source, _), constants in sorted(seen.items(), key=lambda kv: kv[0]):
        digest = hashlib.sha1(f"{source}\n{sorted(constants.items())}".encode()).hexdigest()[:10]
        name = f"{shader}-{digest}"
        if shader in render:
            vs, fs, buffers, targets, depth = render[shader]
            v = Variant(name, shader, source, constants, (renderer.reads,), "render", vs, fs, buffers, targets, depth)
        else:
            v = Variant(name, shader, source, constants, (renderer.reads,))
        out.append(v)
    return out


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
