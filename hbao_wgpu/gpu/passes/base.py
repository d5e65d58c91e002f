"""What every pass shares: the layout entries, the group-0 layouts, the Frame a call hands
its passes, the pipeline cache and the Pass base class (gpu/passes/__init__.py has the
bind-group conventions)."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import numpy as np
import wgpu

from ...camera import Camera, Projection
from ...params import (
    PARAMS_DTYPE,
    WORKGROUP_SIZE,
    projection_constants,
)
from ...scene import TriangleSoup
from ...settings import Settings
from ..resources import LRU, Resources, Targets
from ..shaders import shader_source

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
    dispatches: list = field(default_factory=list)  # names, in order, as encoded
    draws: int = 0
    final: object = None  # the texture holding the finished AO
    probe: object = None  # Settings.layers = 'auto': the staging buffer of the probe's counts
    layer_share: float | None = None  # and the share it measured (AOResult.layer_share)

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
    """One pass: `name` (its label and its key in AOResult.times_ms), `shader`, the
    bind-group `layouts` (group 0, group 1), `constants(settings)` and `encode`."""

    name = ""
    shader = ""
    projected = False  # its shader decodes depth or places points: it takes ORTHO

    def __init__(self, device, shared_layouts: SharedLayouts):
        self.device = device
        self.layouts = self.make_layouts(device, shared_layouts)

    def make_layouts(self, device, shared: SharedLayouts) -> list:
        raise NotImplementedError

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

    def own_group(self, entries: list, label: str):
        return self.device.create_bind_group(layout=self.layouts[1], entries=entries, label=label)

    def encode(self, enc, frame: Frame, pipes: Pipelines, res: Resources, ts) -> None:
        raise NotImplementedError

    def _dispatch(self, enc, frame: Frame, ts, steps, group0=None, groups=None) -> None:
        """One compute pass running `steps` [(dispatch name, pipeline, group 1[, its
        workgroups])] in order over `groups` (default: the AO resolution) where a step
        names none; dispatches in one pass see each other's writes (each is its own
        usage scope)."""
        cp = enc.begin_compute_pass(timestamp_writes=ts, label=self.name)
        cp.set_bind_group(0, group0 or frame.shared_group)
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
    return SharedLayouts(
        compute=_layout(
            device, "shared: params, view_z", [(S.COMPUTE, {"buffer": UNIFORM}), (S.COMPUTE, texel_reads(reads))]
        ),
        params=_layout(device, "shared: params", [(S.COMPUTE, {"buffer": UNIFORM})]),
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
