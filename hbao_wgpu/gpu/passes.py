"""The passes, one object each: its shader, its bind-group layouts, its override
constants from the settings, and an `encode` step that records it into a command
encoder under the timestamp slot the renderer hands it.

Bind groups: group 0 is shared.  Every compute pass binds the constants block at
group 0 binding 0 and (where it reads it) the view-z texture at binding 1
(wgsl/common.wgsl); each pass's own resources are in group 1.  The float textures
the compute passes read per sample (load_r32, load_rg32, load_rgba32: wgsl/reads_*.wgsl)
are bound as sampled or as read-only storage textures, one kind per renderer
(SharedLayouts.reads).  The G-buffer render pass has only its camera uniform, at group 0.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import numpy as np
import wgpu

from ..camera import Camera, Projection, aabb_in_frustum, camera_block
from ..facing import vertex_orientation
from ..params import (
    BLUR_BLOCK,
    DEPTH_CODE,
    DEPTH_MIP_LEVELS,
    LAYER_PROBE_DELTA,
    LAYER_PROBE_STRIDE,
    PARAMS_DTYPE,
    WORKGROUP_SIZE,
    blur_plan,
    guard_texels,
    hbao_constants,
    layer_separation,
    probe_settings,
    projection_constants,
    resolution_constants,
)
from ..scene import TriangleSoup
from ..settings import Settings
from .resources import LRU, NOISE_SIZE, Resources, Targets
from .shaders import shader_source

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


class GBufferPass(Pass):
    """Rasterise the mesh: view-space face normal and encoded depth per pixel, and the
    view z the compute passes read (a second colour target: a mesh render has no
    depth-linearisation pass)."""

    name = shader = "gbuffer"
    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self.camera_buffer = device.create_buffer(
            size=3 * 64, usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST, label="camera"
        )
        self.group = self.camera_group()
        self.cull = True  # frustum-cull whole mesh parts

    vertex_entry, fragment_entry = "vs_main", "fs_main"

    def vertex_layouts(self) -> list:
        """The vertex buffers the pipeline reads: float32x3 positions at location 0."""
        return [VERTEX_POSITIONS]

    def set_vertex_buffers(self, rp, mesh: GpuMesh) -> None:
        rp.set_vertex_buffer(0, mesh.vertex_buffer)

    def make_layouts(self, device, shared):
        return [_layout(device, "gbuffer: camera", [(S.VERTEX | S.FRAGMENT, {"buffer": UNIFORM})])]

    def constants(self, settings):
        return {"DEPTH_ENCODING": DEPTH_CODE[settings.depth_encoding]}

    def camera_group(self):
        return self.device.create_bind_group(
            layout=self.layouts[0], entries=[{"binding": 0, "resource": {"buffer": self.camera_buffer}}], label="camera"
        )

    def targets(self, t: Targets) -> tuple:
        """The attachments this pass writes: the G-buffer, its view z and the depth buffer."""
        return t.gbuffer, t.view_z, t.depth

    at_ao_resolution = False  # PeelPass: rasterises at the AO resolution

    def camera_bytes(self, frame: Frame) -> bytes:
        """The camera uniform of the frame, at full resolution or (at_ao_resolution) the AO resolution's."""
        assert frame.camera is not None and frame.mesh is not None  # a mesh render's pass
        factor = frame.targets.factor if self.at_ao_resolution else 1
        return camera_block(frame.camera, frame.mesh.origin, factor)

    def bind_group(self, frame: Frame):
        return self.group

    def build(self, device, module, layout, constants):
        return device.create_render_pipeline(
            layout=layout,
            label=self.name,
            vertex={
                "module": module,
                "entry_point": self.vertex_entry,
                "constants": constants,
                "buffers": self.vertex_layouts(),
            },
            primitive={"topology": "triangle-list", "cull_mode": "none"},
            depth_stencil={"format": "depth32float", "depth_write_enabled": True, "depth_compare": "greater"},
            fragment={
                "module": module,
                "entry_point": self.fragment_entry,
                "constants": constants,
                "targets": [{"format": "rgba32float"}, {"format": "r32float"}],
            },
        )

    def encode(self, enc, frame, pipes, res, ts):
        mesh, camera, t = frame.mesh, frame.camera, frame.targets
        self.device.queue.write_buffer(self.camera_buffer, 0, self.camera_bytes(frame))
        gbuffer, view_z, depth = self.targets(t)
        clear = {"load_op": "clear", "store_op": "store"}
        rp = enc.begin_render_pass(
            color_attachments=[
                {"view": t.view(gbuffer), "clear_value": (0, 0, 0, 1), **clear},
                {"view": t.view(view_z), "clear_value": (0, 0, 0, 0), **clear},  # 0: background
            ],
            depth_stencil_attachment={
                "view": t.view(depth),
                "depth_clear_value": 0.0,  # reversed Z: 0 is far
                "depth_load_op": "clear",
                "depth_store_op": "store",
            },
            timestamp_writes=ts,
            label=self.name,
        )
        rp.set_pipeline(self.pipeline(pipes, frame))
        rp.set_bind_group(0, self.bind_group(frame))
        self.set_vertex_buffers(rp, mesh)
        rp.set_index_buffer(mesh.index_buffer, "uint32")
        for first, count, bounds in mesh.parts or ((0, mesh.index_count // 3, mesh.bounds),):
            if self.cull and not aabb_in_frustum(bounds, camera):
                continue  # no pixel of this part can be drawn: skip its vertices entirely
            rp.draw_indexed(3 * count, 1, 3 * first)
            frame.draws += 1
        rp.end()
        frame.dispatches.append(self.name)


class PeelPass(GBufferPass):
    """Settings.layers = 2: the second depth layer, rasterised again with a fragment
    shader that keeps only surfaces at least params.layer_separation behind layer 1's
    view z at their pixel (wgsl/gbuffer_peel.wgsl), into the layer-2 G-buffer and its
    view z.  It rasterises at the AO resolution directly, the projection moved so that
    texel i samples the centre of full-resolution texel f*i (camera.ao_resolution_clip),
    and compares with layer 1's view z there (the downsample's texel f*i): the same
    surfaces the full-resolution peel finds at those pixels, but f^2 fewer fragments and
    no layer-2 downsample (tests/gpu/test_layers.py::
    test_low_resolution_peel_samples_layer_one_texels).  Nothing reads layer 2 at full
    resolution: the march reads its view z at the AO resolution, the upsample layer 1's."""

    name = "gbuffer_peel"
    shader = "gbuffer_peel"
    at_ao_resolution = True  # texel i samples the centre of full-resolution texel f*i
    vertex_entry, fragment_entry = "vs_peel", "fs_peel"

    def vertex_layouts(self) -> list:
        """Positions, and at location 1 each vertex's facing flag (hbao_wgpu/facing.py)."""
        orient = {"format": "float32", "offset": 0, "shader_location": 1}
        return [VERTEX_POSITIONS, {"array_stride": 4, "step_mode": "vertex", "attributes": [orient]}]

    def set_vertex_buffers(self, rp, mesh: GpuMesh) -> None:
        super().set_vertex_buffers(rp, mesh)
        if mesh.orientation_buffer is None:
            if mesh.soup is not None:
                flags = vertex_orientation(mesh.soup.vertices, mesh.soup.faces)
            else:  # a mesh uploaded without its soup: no facing known, every fragment a front face
                flags = np.zeros(int(mesh.vertex_buffer.size) // 12, np.float32)  # type: ignore[attr-defined]
            mesh.orientation_buffer = self.device.create_buffer_with_data(
                data=flags, usage=wgpu.BufferUsage.VERTEX, label="vertex orientation"
            )
        rp.set_vertex_buffer(1, mesh.orientation_buffer)

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self.peel_buffer = device.create_buffer(
            size=16, usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST, label="peel"
        )

    def make_layouts(self, device, shared):
        entries = [
            (S.VERTEX | S.FRAGMENT, {"buffer": UNIFORM}),
            (S.FRAGMENT, {"texture": UNFILTERABLE}),
            (S.FRAGMENT, {"buffer": UNIFORM}),
        ]
        return [_layout(device, "gbuffer_peel: camera, layer-1 view z, peel", entries)]

    def camera_group(self):
        return None  # per frame: it holds the frame's layer-1 view z (bind_group)

    def targets(self, t: Targets) -> tuple:
        return t.layer2.gbuffer_low, t.layer2.view_z_low, t.layer2.depth_low

    def bind_group(self, frame: Frame):
        t = frame.targets
        sep = np.array([layer_separation(frame.settings), 0, 0, 0], np.float32)
        self.device.queue.write_buffer(self.peel_buffer, 0, sep)

        def make():
            # layer 1's view z at the AO resolution (DownsamplePass, before this pass): texel i is
            # full-resolution texel f*i, the one whose centre this pass's texel i samples
            views = ({"buffer": self.camera_buffer}, t.view(t.view_z_low), {"buffer": self.peel_buffer})
            return self.device.create_bind_group(
                layout=self.layouts[0],
                entries=[{"binding": i, "resource": v} for i, v in enumerate(views)],
                label=self.name,
            )

        return t.bind_groups.get(self.name, make)


class LinearizeDepthPass(Pass):
    """Decode the depth of a G-buffer from elsewhere (Renderer.render_gbuffer_input) once
    into the view-z texture the later passes read (the G-buffer passes write their own).
    `layer` 2 decodes the given second-layer G-buffer into the layer-2 view z, with the
    layouts (and so the pipeline) of the layer-1 pass `first`."""

    name = shader = "linearize_depth"
    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts, layer: int = 1, first: LinearizeDepthPass | None = None):
        self.layer = layer
        if layer == 2:
            if first is None:
                raise ValueError("the layer-2 linearisation pass shares the layouts of a layer-1 pass: give `first`")
            self.name, self.device, self.layouts = "linearize_depth_2", device, first.layouts
        else:
            super().__init__(device, shared_layouts)

    def make_layouts(self, device, shared):
        own = _layout(
            device,
            "linearize_depth: gbuffer, view_z out",
            [(S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": STORE_R32})],
        )
        return [shared.params, own]

    def constants(self, settings):
        return {"DEPTH_ENCODING": DEPTH_CODE[settings.depth_encoding]}

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        src, dst = (t.gbuffer, t.view_z) if self.layer == 1 else (t.layer2.gbuffer, t.layer2.view_z)

        def make():
            return self.own_group(
                [{"binding": 0, "resource": t.view(src)}, {"binding": 1, "resource": t.view(dst)}], self.name
            )

        group = t.bind_groups.get(self.name, make)
        steps = [(self.name, self.pipeline(pipes, frame), group)]
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)


class _GBufferWriterPass(Pass):
    """A pass that writes G-buffer normals into a scratch rgba32float texture of its own
    (one per image size, bounded), which is then copied over the G-buffer."""

    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self._textures = LRU(4)

    def scratch(self, t: Targets, label: str):
        return _gbuffer_scratch(self.device, self._textures, t, label)


class NormalsPass(_GBufferWriterPass):
    """Normals from the view z alone (wgsl/normals.wgsl), for a G-buffer given without
    normals: written into a texture of its own, then copied over the G-buffer, so the
    later passes read them as they read given ones."""

    name = shader = "normals"

    def make_layouts(self, device, shared):
        tex, r32 = (S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, shared.r32)
        own = _layout(
            device, "normals: gbuffer, view_z, gbuffer out", [tex, r32, (S.COMPUTE, {"storage_texture": STORE_RGBA32})]
        )
        return [shared.params, own]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        out, out_view = self.scratch(t, "derived normals")

        def make():
            views = (t.view(t.gbuffer), t.view(t.view_z), out_view)
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        group = t.bind_groups.get((self.name, id(out)), make)
        steps = [(self.name, self.pipeline(pipes, frame), group)]
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)
        enc.copy_texture_to_texture({"texture": out}, {"texture": t.gbuffer}, (t.width, t.height, 1))


def _gbuffer_scratch(device, cache: LRU, t: Targets, label: str):
    """(texture, view): an rgba32float storage texture of the G-buffer's size, kept in
    `cache`, for a pass that writes G-buffer texels and copies them over the G-buffer."""

    def make():
        usage = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
        tex = device.create_texture(size=(t.width, t.height, 1), format="rgba32float", usage=usage, label=label)
        return tex, tex.create_view(label=label)

    return cache.get((t.width, t.height), make)


class DownsamplePass(Pass):
    """View z at the AO resolution: one fixed source texel of each block (wgsl/downsample.wgsl),
    layer 1's and a given layer 2's."""

    name = shader = "downsample"

    def make_layouts(self, device, shared):
        own = _layout(
            device,
            "downsample: view_z, view_z low out",
            [(S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": STORE_R32})],
        )
        return [shared.params, own]

    def constants(self, settings):
        return resolution_constants(settings)

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        pipe = pipes.get(self, self.constants(frame.settings))
        pairs = [(self.name, t.view_z, t.view_z_low)]
        if frame.settings.layers == 2 and frame.mesh is None:
            # a given layer 2 through the same texel of each block: an AO texel's two view z
            # are the two layers of one source pixel (tests/gpu/test_layers.py::
            # test_given_second_layer_goes_through_bit_for_bit); a mesh's is peeled at the
            # AO resolution at those pixels' centres (PeelPass), nothing to downsample
            pairs.append((f"{self.name}_2", t.layer2.view_z, t.layer2.view_z_low))
        steps = []
        for name, src, dst in pairs:

            def make(name=name, src=src, dst=dst):
                entries = [{"binding": 0, "resource": t.view(src)}, {"binding": 1, "resource": t.view(dst)}]
                return self.own_group(entries, name)

            steps.append((name, pipe, t.bind_groups.get(name, make)))
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group)


class DepthMipsPass(Pass):
    """Settings.depth_mips: the view-z MIP chain at the AO resolution (resources.DepthMips):
    level 0 copied from the AO resolution's view z, then one dispatch per coarser level l,
    each taking texel i * 2^l of that view z into its place in the chain's texture
    (wgsl/depth_mips.wgsl)."""

    name = shader = "depth_mips"

    def make_layouts(self, device, shared):
        tex_in, tex_out = (S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": STORE_R32})
        return [shared.params, _layout(device, "depth_mips: view z low, chain out", [tex_in, tex_out])]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        m = t.depth_mips
        src = {"texture": t.view_z_low}
        enc.copy_texture_to_texture(src, {"texture": m.texture}, (t.low_width, t.low_height, 1))

        def make():
            entries = [{"binding": 0, "resource": t.view(t.view_z_low)}, {"binding": 1, "resource": m.all}]
            return self.own_group(entries, self.name)

        group = t.bind_groups.get(self.name, make)
        steps = []
        for lvl in range(1, DEPTH_MIP_LEVELS + 1):
            size = (m.size[0] >> lvl, m.size[1] >> lvl)
            steps.append((f"{self.name}_{lvl}", pipes.get(self, {"MIP_LEVEL": lvl}), group, _groups(*size)))
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group)


class LayerPairPass(Pass):
    """Settings.layers = 2 (and 'auto', before its probe): both layers' view z at the AO
    resolution copied into one texture (resources.Layer2.pair: rg32float, or rgba32float
    where the device cannot store rg32float; wgsl/layer_pair.wgsl, layer_pair_rgba.wgsl),
    which the two-layer march reads with one load per sample."""

    name = "layer_pair"

    def make_layouts(self, device, shared):
        self.shader = "layer_pair" if shared.pair_format == "rg32float" else "layer_pair_rgba"
        store = {"access": "write-only", "format": shared.pair_format, "view_dimension": "2d"}
        entries = [(S.COMPUTE, shared.r32), (S.COMPUTE, {"storage_texture": store})]
        return [shared.compute, _layout(device, "layer_pair: layer-2 view z low, pair out", entries)]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets

        def make():
            views = (t.view(t.layer2.view_z_low), t.view(t.layer2.pair))
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        self._dispatch(enc, frame, ts, [(self.name, pipes.get(self, {}), t.bind_groups.get(self.name, make))])


class TilesPass(Pass):
    """Tile lists (wgsl/tile_list.wgsl): the tiles of AO texels a pass runs over (those
    that need its work, by its own test), written with each list's indirect dispatch
    arguments to its buffer; the others get AO 1 in the pass's output(s).  Run as the
    first dispatch of a pass's compute pass (HbaoPass: its list and the blur's; the
    upsample: its own; and the gather-ceiling benchmark).  `textures`: its group-1
    textures before the lists, each the SharedLayouts property of a texture it reads
    ('r32') or 'out' (an AO texture it writes); `lists`: how many list buffers follow."""

    def __init__(
        self, device, shared_layouts: SharedLayouts, name: str, shader: str, textures: tuple, lists=1, reads_z=True
    ):
        self.name, self.shader, self._textures, self._lists = name, shader, textures, lists
        self._reads_z = reads_z  # False: group 0 is the constants alone (its pass binds no AO-resolution view z)
        super().__init__(device, shared_layouts)

    def make_layouts(self, device, shared):
        entry = lambda k: {"storage_texture": STORE_R32} if k == "out" else getattr(shared, k)
        entries = [(S.COMPUTE, entry(k)) for k in self._textures] + [(S.COMPUTE, {"buffer": STORAGE})] * self._lists
        group0 = shared.compute if self._reads_z else shared.params
        return [group0, _layout(device, f"{self.name}: {', '.join(self._textures)}, tiles", entries)]

    def constants(self, settings):
        return resolution_constants(settings)

    def step(self, enc, frame: Frame, pipes: Pipelines, res: Resources, textures: tuple, lists: tuple) -> tuple:
        """Reset each list buffer of `lists` ((buffer, tiles its pass runs per workgroup),
        ...; a copy into `enc`, so before the compute pass that runs the step) and return
        the dispatch step listing into them, `textures` bound as `self.textures` says:
        one invocation per tile (wgsl/tiles.wgsl)."""
        t = frame.targets
        across, down = -(-t.low_width // WORKGROUP_SIZE), -(-t.low_height // WORKGROUP_SIZE)  # tiles
        n = across * down
        for buf, per_group in lists:
            # rows enough that the columns stay within the workgroups a dimension allows
            units = -(-n // per_group)
            enc.copy_buffer_to_buffer(res.tile_header(max(1, -(-units // res.max_groups))), 0, buf, 0, 16)

        def make():
            views = [t.view(v) for v in textures] + [{"buffer": buf} for buf, _ in lists]
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        group = t.bind_groups.get((self.name, *map(id, textures)), make)
        return (self.name, pipes.get(self, self.constants(frame.settings)), group, _groups(across, down))


class HbaoPass(Pass):
    """March the horizons per pixel (HBAO or GTAO) into the raw AO texture: with `tiled`
    (the default; Renderer.tiles) over the tiles TilesPass lists, else over the image."""

    name = shader = "hbao"
    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        # wgsl/tiles.wgsl: its list and the blur's (BlurPass), AO 1 into its output and the blur's
        self.tiles = TilesPass(device, shared_layouts, "hbao_tiles", "tiles", ("out", "out", "out"), lists=2)
        self.tiled = True
        self.form = "cpu"  # SHADER_FORMS: which march loop the pass compiles (Renderer(forms=...))

    def make_layouts(self, device, shared):
        own = _layout(
            device,
            "hbao: gbuffer, noise, ao out, layer-2 view z, view-z mips, tiles",
            [
                (S.COMPUTE, {"texture": UNFILTERABLE}),
                (S.COMPUTE, {"texture": UNFILTERABLE}),
                (S.COMPUTE, {"storage_texture": STORE_R32}),
                (S.COMPUTE, shared.rg32),
                (S.COMPUTE, {"texture": UNFILTERABLE}),
                (S.COMPUTE, {"buffer": READ_STORAGE}),
            ],
        )
        return [shared.compute, own]

    def steps(self, enc, frame: Frame, pipes: Pipelines, res: Resources, group, out, pipe=None, make_list=True) -> list:
        """The pass's dispatch steps writing AO texture `out` through `group` (its group 1,
        or the gather ceiling's): with `tiled`, the tile list first (reset in `enc`;
        not with make_list=False, which leaves the list of the frame before) and then
        `pipe` (default: the pass's own, TILED) over the listed tiles."""
        if not self.tiled:
            return [(self.name, pipe or self.pipeline(pipes, frame), group)]
        own = pipe or self.pipeline(pipes, frame, TILED=1)
        t = frame.targets
        march = (self.name, own, group, Indirect(t.tiles))
        if not make_list:
            return [march]
        lists = ((t.tiles, 1), (t.blur_tiles, BLUR_BLOCK))
        return [self.tiles.step(enc, frame, pipes, res, (out, t.ao[1], t.ao[2]), lists), march]

    def constants(self, settings):
        return {**hbao_constants(settings, NOISE_SIZE), **SHADER_FORMS[self.form]}

    def group(self, frame: Frame, res: Resources, s: Settings, out: int):
        """Group 1 for settings `s`, writing AO buffer t.ao[out] (cached per frame size)."""
        t = frame.targets
        shift = guard_texels(frame.guard, s)  # the image's pixels keep their noise under a guard band
        noise = res.noise_view(s.noise, s.noise_seed, shift)
        # two layers: both view z in one texel (LayerPairPass); with one layer the shader
        # never reads binding 3 (LAYERS = 1 compiles the read out) and no layer-2 texture
        # exists: a 1x1 texture of the pair format stands in for it (the binding's format)
        z2 = t.view(t.layer2.pair) if s.layers == 2 else res.unread_pair_view()

        # without depth_mips binding 4 is never read (DEPTH_MIPS = 0) and no chain exists
        mips = t.depth_mips.all if s.depth_mips else t.view(t.view_z_low)

        def make():
            views = (t.view(t.gbuffer), noise, t.view(t.ao[out]), z2, mips, {"buffer": t.tiles})
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        return t.bind_groups.get((self.name, s.noise, s.noise_seed, s.layers, shift, out, s.depth_mips), make)

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        group = self.group(frame, res, frame.settings, 0)
        self._dispatch(enc, frame, ts, self.steps(enc, frame, pipes, res, group, t.ao[0]))
        frame.final = t.ao[0]


class LayerProbePass(Pass):
    """Settings.layers = 'auto': the probe march (params.probe_settings) with one and with
    two layers into the blur buffers t.ao[1], t.ao[2] (free until the blur), then a count
    of the surface texels and of those layer 2 darkens (wgsl/layer_probe.wgsl) copied
    into `frame.probe`, a staging buffer the renderer reads before the HBAO pass."""

    name = shader = "layer_probe"

    def __init__(self, device, shared_layouts: SharedLayouts, hbao: HbaoPass):
        super().__init__(device, shared_layouts)
        self.hbao = hbao
        usage = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC | wgpu.BufferUsage.COPY_DST
        self.counts = device.create_buffer(size=8, usage=usage, label="layer probe counts")

    def make_layouts(self, device, shared):
        tex = (S.COMPUTE, {"texture": UNFILTERABLE})
        own = _layout(device, "layer_probe: ao one, ao two, counts", [tex, tex, (S.COMPUTE, {"buffer": STORAGE})])
        return [shared.compute, own]

    def encode(self, enc, frame, pipes, res, ts):
        t, probe = frame.targets, probe_settings(frame.settings)
        # every LAYER_PROBE_STRIDE-th AO texel per axis, written compactly
        groups = _groups(-(-t.low_width // LAYER_PROBE_STRIDE), -(-t.low_height // LAYER_PROBE_STRIDE))
        enc.clear_buffer(self.counts)
        steps = []
        for layers in (1, 2):
            # both runs march sectors (hbao.wgsl, LAYERS = 2), the first as if layer 2
            # were empty (LAYER2_EMPTY): the difference is what layer 2 adds, not what
            # the sector march differs from the horizon by
            group = self.hbao.group(frame, res, probe, layers)
            empty = {"LAYER2_EMPTY": 1} if layers == 1 else {}
            constants = {**self.hbao.constants(probe), **projection_constants(frame.proj), **empty}
            pipe = pipes.get(self.hbao, {**constants, "STRIDE": LAYER_PROBE_STRIDE})
            steps.append((f"{self.name}_hbao_{layers}", pipe, group, groups))

        def make():
            views = (t.view(t.ao[1]), t.view(t.ao[2]), {"buffer": self.counts})
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        count = pipes.get(self, {"DELTA": LAYER_PROBE_DELTA, "STRIDE": LAYER_PROBE_STRIDE})
        steps.append((self.name, count, t.bind_groups.get(self.name, make), groups))
        self._dispatch(enc, frame, ts, steps)
        frame.probe = res.staging(8)
        enc.copy_buffer_to_buffer(self.counts, 0, frame.probe, 0, 8)


class BlurPass(Pass):
    """The blur's dispatches (Settings.blur, blur_passes: params.blur_plan), one axis
    each, ping-ponging between the two blur textures; an invocation blurs BLUR_BLOCK
    texels along its axis (wgsl/blur.wgsl).  `plan` makes the list
    (benchmarks/blur_ab.py swaps it to time another plan in the same process)."""

    name = shader = "blur"
    plan = staticmethod(blur_plan)

    def __init__(self, device, shared_layouts: SharedLayouts, hbao: HbaoPass):
        super().__init__(device, shared_layouts)
        self.hbao = hbao

    @property
    def tiled(self) -> bool:
        """Over the blur list the HBAO pass's list step makes (wgsl/tiles.wgsl), so with
        the HBAO pass's own `tiled`."""
        return self.hbao.tiled

    def make_layouts(self, device, shared):
        own = _layout(
            device,
            "blur: kernel, src, dst, tiles",
            [
                (S.COMPUTE, {"buffer": UNIFORM}),
                (S.COMPUTE, shared.r32),
                (S.COMPUTE, {"storage_texture": STORE_R32}),
                (S.COMPUTE, {"buffer": READ_STORAGE}),
            ],
        )
        return [shared.compute, own]

    def encode(self, enc, frame, pipes, res, ts):
        """With `tiled`, each dispatch over the blur list (made with the HBAO pass's, which
        put AO 1 into both blur textures at the tiles left out)."""
        t = frame.targets
        src, steps = 0, []
        for i, step in enumerate(self.plan(frame.settings)):
            dst = 1 + i % 2
            kernel = res.kernel_buffer(step.weights)

            def make(kernel=kernel, src=src, dst=dst):
                return self.own_group(
                    [
                        {"binding": 0, "resource": {"buffer": kernel}},
                        {"binding": 1, "resource": t.view(t.ao[src])},
                        {"binding": 2, "resource": t.view(t.ao[dst])},
                        {"binding": 3, "resource": {"buffer": t.blur_tiles}},
                    ],
                    f"blur {src}->{dst}",
                )

            group = t.bind_groups.get((self.name, tuple(np.round(step.weights, 12)), src, dst), make)
            consts = {"AXIS": step.axis, "RADIUS": len(step.weights) - 1, "BILATERAL": int(step.bilateral)}
            if self.tiled:
                consts["TILED"] = 1
            groups = Indirect(t.blur_tiles) if self.tiled else self.groups(t, step.axis)
            steps.append((step.name, pipes.get(self, consts), group, groups))
            src = dst
        self._dispatch(enc, frame, ts, steps)
        frame.final = t.ao[src]

    def groups(self, t: Targets, axis: int) -> tuple[int, int, int]:
        """Workgroups covering the AO resolution, BLUR_BLOCK texels per invocation along `axis`."""
        w, h = t.low_width, t.low_height
        return _groups(-(-w // BLUR_BLOCK), h) if axis == 0 else _groups(w, -(-h // BLUR_BLOCK))


class UpsamplePass(Pass):
    """AO from the AO resolution to the full one, depth- and normal-aware, one invocation
    per block of full-resolution pixels (wgsl/upsample.wgsl): with `tiled` (the default;
    Renderer.tiles) over the tiles of blocks with a surface pixel (wgsl/tiles_upsample.wgsl)."""

    name = shader = "upsample"
    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self.tiles = TilesPass(
            device, shared_layouts, "upsample_tiles", "tiles_upsample", ("r32", "out"), reads_z=False
        )  # lists=1
        self.tiled = True

    def make_layouts(self, device, shared):
        r32 = (S.COMPUTE, shared.r32)
        own = _layout(
            device,
            "upsample: gbuffer, view_z, ao low, ao out, tiles",
            [
                (S.COMPUTE, shared.rgba32),
                r32,
                r32,
                (S.COMPUTE, {"storage_texture": STORE_R32}),
                (S.COMPUTE, {"buffer": READ_STORAGE}),
            ],
        )
        # group 0 without the AO-resolution view z (the shader reads it at full resolution, where
        # the downsample took it), so that the storage form fits WebGPU's default 4 storage textures
        return [shared.params, own]

    def constants(self, settings):
        return resolution_constants(settings)

    def encode(self, enc, frame, pipes, res, ts):
        t, src = frame.targets, frame.final

        def make():
            views = [t.view(v) for v in (t.gbuffer, t.view_z, src, t.ao_full)] + [{"buffer": t.upsample_tiles}]
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        group = t.bind_groups.get((self.name, id(src)), make)
        # one invocation per AO texel: its block of full-resolution pixels
        if self.tiled:
            listed = self.tiles.step(enc, frame, pipes, res, (t.view_z, t.ao_full), ((t.upsample_tiles, 1),))
            steps = [listed, (self.name, self.pipeline(pipes, frame, TILED=1), group, Indirect(t.upsample_tiles))]
        else:
            steps = [(self.name, self.pipeline(pipes, frame), group)]
        self._dispatch(enc, frame, ts, steps, group0=frame.low_params_group)
        frame.final = t.ao_full


class ImportDepthPass(_GBufferWriterPass):
    """Renderer.encode_ao's first pass, in place of the depth linearisation: the view z
    and G-buffer normals from the caller's depth texture (and normals texture, if
    given), decoded as gpu/external.py's TextureInput says (wgsl/import_depth.wgsl)."""

    name = shader = "import_depth"

    def make_layouts(self, device, shared):
        tex = (S.COMPUTE, {"texture": UNFILTERABLE})
        own = _layout(
            device,
            "import_depth: depth, normals, decode, view_z out, gbuffer out",
            [
                tex,
                tex,
                (S.COMPUTE, {"buffer": UNIFORM}),
                (S.COMPUTE, {"storage_texture": STORE_R32}),
                (S.COMPUTE, {"storage_texture": STORE_RGBA32}),
            ],
        )
        return [shared.params, own]

    def encode(self, enc, frame, pipes, res, ts):
        t, x = frame.targets, frame.external
        g_out, g_view = self.scratch(t, "imported normals")
        # without HAS_NORMALS binding 1 is never read: any texture this pass does not write
        normals = x.normals if x.normals is not None else t.view(t.ao[0])
        consts = {"DEPTH_KIND": x.kind_code, **projection_constants(frame.proj)}
        layers = [(self.name, x.depth, normals, t.view_z, {"HAS_NORMALS": int(x.normals is not None)})]
        if x.depth2 is not None:  # LAYER2 reads layer 1's view z, written by the dispatch before
            layers.append((f"{self.name}_2", x.depth2, t.view(t.view_z), t.layer2.view_z, {"LAYER2": 1}))
        steps = []
        for name, depth, second, z_out, own in layers:
            views = (depth, second, {"buffer": x.decode}, t.view(z_out), g_view)
            # made per call, never cached: the caller's views may be new objects every frame (pygfx makes
            # them so), and a cache keyed on them would keep them alive or match a recycled id
            group = self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], name)
            steps.append((name, pipes.get(self, {**consts, **own}), group))
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)
        if x.normals is not None:  # without, the normals pass writes every G-buffer texel itself
            enc.copy_texture_to_texture({"texture": g_out}, {"texture": t.gbuffer}, (t.width, t.height, 1))


class ExportPass(Pass):
    """Renderer.encode_ao's last pass: the finished AO into the caller's texture of
    `format` (wgsl/export_<format>.wgsl; rgba formats get (ao, ao, ao, 1))."""

    name = "export"

    def __init__(self, device, shared_layouts: SharedLayouts, format: str):
        self.format, self.shader = format, f"export_{format}"
        super().__init__(device, shared_layouts)

    def make_layouts(self, device, shared):
        store = {"access": "write-only", "format": self.format, "view_dimension": "2d"}
        own = _layout(
            device,
            f"export: ao, {self.format} out",
            [(S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": store})],
        )
        return [shared.params, own]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        entries = [{"binding": 0, "resource": t.view(frame.final)}, {"binding": 1, "resource": frame.external.out}]
        steps = [(self.shader, pipes.get(self, {}), self.own_group(entries, self.shader))]
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)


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
