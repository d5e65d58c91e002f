"""What every pass shares: the layout entries, the group-0 layouts, the Frame a call hands
its passes, the pipeline cache and the Pass base class (gpu/passes/__init__.py has the
bind-group conventions)."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import wgpu

from ...camera import Camera, Projection
from ...params import PARAMS_DTYPE, WORKGROUP_SIZE, projection_constants
from ...scene import TriangleSoup
from ...settings import Settings
from ..resources import LRU, Resources, Targets
from ..shaders import register_bindings, shader_source

S = wgpu.ShaderStage
UNFILTERABLE = {"sample_type": "unfilterable-float", "view_dimension": "2d"}
STORE_R32 = {"access": "write-only", "format": "r32float", "view_dimension": "2d"}
STORE_RGBA32 = {"access": "write-only", "format": "rgba32float", "view_dimension": "2d"}
UNIFORM = {"type": "uniform"}
STORAGE = {"type": "storage"}
READ_STORAGE = {"type": "read-only-storage"}
VERTEX_POSITIONS = {
    "array_stride": 12,
    "step_mode": "vertex",
    "attributes": [{"format": "float32x3", "offset": 0, "shader_location": 0}],
}


# The HBAO march's loop forms by adapter kind (Renderer(forms=...)), as override constants
# over hbao_constants: 'cpu' keeps the forms that lavapipe runs fastest (a fixed-count loop
# of masked samples up to params.UNROLL_STEPS, else samples loaded in pairs); 'gpu' is one
# step loop, one sample a step, as published GPU implementations march.  The same samples
# in the same order: the same AO (tests/gpu/test_forms.py).
SHADER_FORMS = {"cpu": {}, "gpu": {"UNROLL_STEPS": 0, "PAIR_LOADS": 0}}


@dataclass(frozen=True)
class Binding:
    """One binding of a pass, declared once: the pass's bind-group layout entry, its
    bind-group entry and its WGSL line (shaders.register_bindings) all come from it, in the order
    of the pass's `bindings`.

    name: the WGSL variable.  kind: 'texture' (a sampled unfilterable float texture),
    'r32' / 'rg32' / 'rgba32' (a float texture read per sample with load_r32 /
    load_rg32 / load_rgba32, sampled or read-only storage as the renderer reads,
    SharedLayouts), 'store' (a write-only storage texture of format `type`), 'uniform',
    'storage' (read-write) or 'read_storage' (a buffer holding WGSL type `type`).
    resource: the frame resource bound by default (frame_resource); a pass gives the
    others when it binds (Pass.bind).  visibility: the shader stages that see it."""

    name: str
    kind: str
    type: str = ""
    resource: str = ""
    visibility: int = S.COMPUTE

    def layout_entry(self, shared: SharedLayouts | None) -> dict:
        if self.kind in _READ_KINDS:
            if shared is None:
                raise ValueError(f"binding {self.name!r}: a per-sample read needs the renderer's read kind")
            return getattr(shared, self.kind)
        if self.kind == "store":
            return {"storage_texture": {"access": "write-only", "format": self.type, "view_dimension": "2d"}}
        return _FIXED_KINDS[self.kind][0]

    def wgsl(self, group: int, binding: int) -> str:
        head = f"@group({group}) @binding({binding})"
        if self.kind in _READ_KINDS:
            return f"{head} var {self.name}: {_READ_KINDS[self.kind]};"
        if self.kind == "store":
            return f"{head} var {self.name}: texture_storage_2d<{self.type}, write>;"
        space = _FIXED_KINDS[self.kind][1]
        if space is None:
            return f"{head} var {self.name}: texture_2d<f32>;"
        return f"{head} var<{space}> {self.name}: {self.type};"


# the WGSL aliases of wgsl/reads_*.wgsl, one per per-sample read kind
_READ_KINDS = {"r32": "TexR32", "rg32": "TexRG32", "rgba32": "TexRGBA32"}
# kind: (layout entry, WGSL address space; None: a sampled texture)
_FIXED_KINDS = {
    "texture": ({"texture": UNFILTERABLE}, None),
    "uniform": ({"buffer": UNIFORM}, "uniform"),
    "storage": ({"buffer": STORAGE}, "storage, read_write"),
    "read_storage": ({"buffer": READ_STORAGE}, "storage, read"),
}


# group 0 of the compute passes (wgsl/common.wgsl includes its lines): the constants, and
# the view z at the AO resolution for the passes whose group 0 is SharedLayouts.compute
SHARED_BINDINGS = (
    Binding("P", "uniform", "Params", "params"),
    Binding("zbuf", "r32", resource="view_z_low"),
)
register_bindings("shared", 0, SHARED_BINDINGS)  # `#include "shared_bindings.wgsl"`


def frame_resource(frame: Frame, name: str):
    """The frame's resource called `name` (a Binding's default): a texture of its
    Targets, one of its buffers or a view."""
    t = frame.targets
    table = {
        "gbuffer": lambda: t.gbuffer,
        "view_z": lambda: t.view_z,
        "view_z_low": lambda: t.view_z_low,
        "ao_raw": lambda: t.ao[0],
        "ao_a": lambda: t.ao[1],
        "ao_b": lambda: t.ao[2],
        "ao_full": lambda: t.ao_full,
        "tiles": lambda: t.tiles,
        "blur_tiles": lambda: t.blur_tiles,
        "upsample_tiles": lambda: t.upsample_tiles,
        "layer2_gbuffer": lambda: t.layer2.gbuffer,
        "layer2_view_z": lambda: t.layer2.view_z,
        "layer2_view_z_low": lambda: t.layer2.view_z_low,
        "layer2_pair": lambda: t.layer2.pair,
        "depth_mips": lambda: t.depth_mips.all,
    }
    if name not in table:
        raise KeyError(f"no frame resource {name!r}; there are {', '.join(sorted(table))}")
    return table[name]()


def texel_reads(reads: str, fmt: str = "r32float") -> dict:
    """The layout entry of a texture of format `fmt` (r32float, rg32float, rgba32float)
    that a shader reads with load_r32 / load_rg32 / load_rgba32: a sampled texture
    ('sampled') or a read-only storage texture ('storage'), as the shader's reads.wgsl
    declares it (hbao_wgpu/gpu/shaders.py)."""
    if reads == "storage":
        return {"storage_texture": {"access": "read-only", "format": fmt, "view_dimension": "2d"}}
    return {"texture": UNFILTERABLE}


@dataclass(frozen=True)
class SharedLayouts:
    """The group-0 layouts (`compute`: constants + view z, for the passes that read view
    z; `params`: constants only, for those that write it) and the kind of texture
    reads (`reads`) every pass's layouts and shaders are made for."""

    compute: object
    params: object
    reads: str = "sampled"
    pair_format: str = "rg32float"  # the layer pair's (resources.PAIR_FORMATS)

    @property
    def r32(self) -> dict:
        """The layout entry of an r32float texture read with load_r32."""
        return texel_reads(self.reads)

    @property
    def rg32(self) -> dict:
        """The layout entry of the layer pair (rg32float or rgba32float) read with load_rg32."""
        return texel_reads(self.reads, self.pair_format)

    @property
    def rgba32(self) -> dict:
        """The layout entry of an rgba32float texture read with load_rgba32."""
        return texel_reads(self.reads, "rgba32float")


@dataclass
class GpuMesh:
    """A mesh uploaded to the device (vertex and index buffers)."""

    vertex_buffer: object
    index_buffer: object
    index_count: int
    bounds: np.ndarray
    parts: tuple = ()  # ((first_face, face_count, bounds (2, 3)), ...) for frustum culling
    origin: np.ndarray | None = None  # float64 world point the vertices are relative to
    soup: TriangleSoup | None = None  # what was uploaded (the peel's facing flags are made from it on first use)
    orientation_buffer: object = None  # float32 per vertex (hbao_wgpu/facing.py), made by PeelPass


@dataclass
class Frame:
    """What one call hands its passes: settings, textures of its size, the shared
    group-0 bind group, and (for the G-buffer pass) the mesh and camera."""

    settings: Settings
    targets: Targets
    shared_group: object = None  # group 0 of the passes that read view z (at the AO resolution)
    params_group: object = None  # group 0 of the passes that write it (full-resolution constants)
    low_params_group: object = None  # the AO-resolution constants alone (the upsample's group 0)
    mesh: GpuMesh | None = None
    camera: Camera | None = None
    proj: Projection | None = None  # the projection (its kind picks the ORTHO constant)
    derive_normals: bool = False  # the G-buffer came without normals: the normals pass makes them
    guard: int = 0  # Settings.guard_band's margin, full-resolution pixels per side (the targets include it)
    external: object = None  # Renderer.encode_ao: the caller's textures (gpu/external.py, TextureInput)
    tiles: bool = True  # the HBAO pass, the blur and the upsample run over tile lists (Renderer.tiles)
    probing: bool = False  # Settings.layers = 'auto' before its probe has run (LayerProbePass)
    graph: Any = None  # the FrameGraph (gpu/graph.py) the frame's passes come from
    dispatches: list = field(default_factory=list)  # names, in order, as encoded
    draws: int = 0
    probe: object = None  # Settings.layers = 'auto': the staging buffer of the probe's counts
    layer_share: float | None = None  # and the share it measured (AOResult.layer_share)

    def source(self, reader, resource: str):
        """The texture holding frame resource `resource` where pass `reader` runs (None:
        once every pass has run), as the frame graph's order makes it."""
        return self.graph.source(self, reader, resource)

    @property
    def shared_groups(self) -> dict:
        """The shared group-0 bind groups by Pass.group0."""
        return {"compute": self.shared_group, "params": self.params_group, "low_params": self.low_params_group}

    @property
    def groups(self) -> tuple[int, int, int]:
        """Workgroups covering the AO resolution."""
        return _groups(self.targets.low_width, self.targets.low_height)

    @property
    def full_groups(self) -> tuple[int, int, int]:
        """Workgroups covering the full image."""
        return _groups(self.targets.width, self.targets.height)


def _groups(w: int, h: int) -> tuple[int, int, int]:
    return (-(-w // WORKGROUP_SIZE), -(-h // WORKGROUP_SIZE), 1)


class Pipelines:
    """Pipelines per (shader, override constants), built once and kept in a bounded
    cache; `compiled` records what each was built from.  `force` holds constants
    that replace a pass's own (Renderer.force_constants)."""

    MAX = 64

    def __init__(self, device, reads: str = "sampled"):
        self.device = device
        self.reads = reads  # which reads.wgsl the shaders include (SharedLayouts.reads)
        self._cache = LRU(self.MAX)
        self._modules: dict = {}
        self.compiled = LRU(self.MAX)
        self.builds = 0
        self.force: dict[str, dict] = {}
        # a tool's last word on a pipeline's override constants, (pass, constants) -> constants
        # (benchmarks/shader_ab.py: an older shader declares fewer); None: as they are
        self.filter_constants = None

    def get(self, p: Pass, constants: dict):
        constants = {**constants, **self.force.get(p.name, {})}
        key = (p.shader, tuple(sorted(constants.items())))
        return self._cache.get(key, lambda: self._build(p, key, constants))

    def module(self, shader: str):
        if shader not in self._modules:
            code = shader_source(shader, self.reads)
            self._modules[shader] = self.device.create_shader_module(code=code, label=shader)
        return self._modules[shader]

    def _build(self, p: Pass, key, constants: dict):
        if self.filter_constants is not None:
            constants = self.filter_constants(p, constants)
        layout = self.device.create_pipeline_layout(bind_group_layouts=p.layouts, label=p.name)
        pipe = p.build(self.device, self.module(p.shader), layout, constants)
        self.compiled.get(key, lambda: (shader_source(p.shader, self.reads), dict(constants)))
        self.builds += 1
        return pipe


class Pass:
    """One pass: `name` (its label and its key in AOResult.times_ms), `shader`, its
    `bindings` (declared once: layout, bind groups and the shader's
    `#include "bindings.wgsl"` lines come from them), `constants(settings)` and `encode`.

    In the frame graph (gpu/graph.py) a pass says when it runs (`runs`) and which named
    frame resources it `reads` and `writes`; the order of a frame's passes follows.
    Compute passes put their own bindings in group 1 after a shared group 0 (`group0`:
    'compute', the AO resolution's constants and view z; 'params', the full
    resolution's constants; 'low_params', the AO resolution's constants alone:
    Frame.shared_groups); a render pass (`group0` None) puts them in group 0."""

    name = ""
    shader = ""
    projected = False  # its shader decodes depth or places points: it takes ORTHO
    bindings: tuple[Binding, ...] = ()
    group0: str | None = "compute"
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()

    def __init__(self, device, shared_layouts: SharedLayouts):
        self.device = device
        self.layouts = self.make_layouts(device, shared_layouts)

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        for shader, bindings in cls.shader_bindings().items():
            register_bindings(shader, 0 if cls.group0 is None else 1, bindings)

    @classmethod
    def shader_bindings(cls) -> dict:
        """{shader: its bindings} of the shaders this pass class runs."""
        return {cls.shader: cls.bindings} if cls.shader and cls.bindings else {}

    @property
    def own_bindings(self) -> tuple[Binding, ...]:
        """The bindings of this pass's shader (`shader` may be picked per instance)."""
        return type(self).shader_bindings()[self.shader]

    def runs(self, frame: Frame) -> bool:
        """Whether the frame's settings and input call for this pass."""
        return True

    def writes_for(self, frame: Frame) -> tuple[str, ...]:
        """The resources this pass writes in `frame` (`writes`, unless it depends on the frame)."""
        return self.writes

    def output(self, frame: Frame, name: str):
        """The texture holding resource `name` once this pass has run (for a resource whose
        texture depends on the passes that ran: the AO)."""
        return frame_resource(frame, name)

    def make_layouts(self, device, shared: SharedLayouts) -> list:
        bindings = self.own_bindings
        own = _layout(
            device,
            f"{self.name}: {', '.join(b.name for b in bindings)}",
            [(b.visibility, b.layout_entry(shared)) for b in bindings],
        )
        if self.group0 is None:
            return [own]
        return [shared.compute if self.group0 == "compute" else shared.params, own]

    def constants(self, settings: Settings) -> dict:
        return {}

    def pipeline(self, pipes: Pipelines, frame: Frame, settings: Settings | None = None, **more):
        """This pass's pipeline for the frame: its constants from the settings (the frame's,
        or `settings`), ORTHO from the projection where the shader takes it, and `more`."""
        extra = projection_constants(frame.proj) if self.projected and frame.proj is not None else {}
        return pipes.get(self, {**self.constants(settings or frame.settings), **extra, **more})

    def build(self, device, module, layout, constants):
        return device.create_compute_pipeline(
            layout=layout, label=self.name, compute={"module": module, "entry_point": "main", "constants": constants}
        )

    def bind(self, frame: Frame, label: str | None = None, cache: bool = True, **given):
        """The bind group of this pass's own bindings for `frame`: each binding gets the
        resource `given` under its name, else the frame resource it names.  Kept in the
        frame size's cache under the resources themselves (so an entry cannot outlive
        what it binds), unless `cache` is False (resources that may be new every call)."""
        t = frame.targets
        resources = []
        for b in self.own_bindings:
            if b.name in given:
                obj = given.pop(b.name)
            elif b.resource:
                obj = frame_resource(frame, b.resource)
            else:
                raise ValueError(f"pass {self.name!r}: nothing given for binding {b.name!r}")
            resources.append(t.view(obj) if isinstance(obj, wgpu.GPUTexture) else obj)
        if given:
            raise ValueError(f"pass {self.name!r} has no binding {', '.join(map(repr, given))}")
        label = label or self.name

        def make():
            entries = [
                {"binding": i, "resource": {"buffer": r} if isinstance(r, wgpu.GPUBuffer) else r}
                for i, r in enumerate(resources)
            ]
            return self.device.create_bind_group(layout=self.layouts[-1], entries=entries, label=label)

        return t.bind_groups.get((self.shader, label, *resources), make) if cache else make()

    def encode(self, enc, frame: Frame, pipes: Pipelines, res: Resources, ts) -> None:
        raise NotImplementedError

    def _dispatch(self, enc, frame: Frame, ts, steps, group0=None, groups=None) -> None:
        """One compute pass running `steps` [(dispatch name, pipeline, group 1[, its
        workgroups])] in order over `groups` (default: the AO resolution) where a step
        names none; dispatches in one pass see each other's writes (each is its own
        usage scope).  Group 0 is `group0`, else the frame's for this pass's `group0`."""
        cp = enc.begin_compute_pass(timestamp_writes=ts, label=self.name)
        cp.set_bind_group(0, group0 or frame.shared_groups[self.group0])
        frame.dispatches += record_steps(cp, steps, groups or frame.groups)
        cp.end()


@dataclass(frozen=True)
class Indirect:
    """A step's workgroups from a buffer (dispatch_workgroups_indirect at offset 0)."""

    buffer: object


def record_steps(cp, steps, groups) -> list:
    """Record `steps` [(dispatch name, pipeline, group 1[, its workgroups: (x, y, z) or
    Indirect])] into compute pass `cp`, over `groups` where a step names none; returns
    the names."""
    for _name, pipe, group, *own in steps:
        cp.set_pipeline(pipe)
        cp.set_bind_group(1, group)
        if own and isinstance(own[0], Indirect):
            cp.dispatch_workgroups_indirect(own[0].buffer, 0)
        else:
            cp.dispatch_workgroups(*(own[0] if own else groups))
    return [step[0] for step in steps]


def _layout(device, label: str, entries: list):
    layout = device.create_bind_group_layout(
        entries=[{"binding": i, "visibility": vis, **kind} for i, (vis, kind) in enumerate(entries)], label=label
    )
    # what a pipeline layout holding it counts against max-storage-textures-per-shader-stage
    layout.hbao_storage_textures = sum("storage_texture" in kind for _, kind in entries)
    return layout


def storage_textures(p: Pass) -> int:
    """The storage textures pass `p`'s pipelines bind in the compute stage (all its
    groups together): what the device's max-storage-textures-per-shader-stage must hold."""
    return sum(getattr(layout, "hbao_storage_textures", 0) for layout in p.layouts)


def shared_layouts(device, reads: str = "sampled", pair_format: str = "rg32float") -> SharedLayouts:
    """Group-0 layouts: `compute` (constants + view z) for the passes that read view
    z, `params` (constants only) for the pass that writes it; view z read as `reads`."""
    kinds = SharedLayouts(None, None, reads, pair_format)  # the read kind the entries take
    entries = [(b.visibility, b.layout_entry(kinds)) for b in SHARED_BINDINGS]
    return SharedLayouts(
        compute=_layout(device, "shared: " + ", ".join(b.name for b in SHARED_BINDINGS), entries),
        params=_layout(device, f"shared: {SHARED_BINDINGS[0].name}", entries[:1]),
        reads=reads,
        pair_format=pair_format,
    )


def params_buffer(device):
    return device.create_buffer(
        size=PARAMS_DTYPE.itemsize, usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST, label="params"
    )


@contextlib.contextmanager
def forced(pipes: Pipelines, pass_name: str, constants: dict):
    old = pipes.force.get(pass_name)
    pipes.force[pass_name] = {**(old or {}), **constants}
    try:
        yield
    finally:
        if old is None:
            pipes.force.pop(pass_name, None)
        else:
            pipes.force[pass_name] = old
