"""`Renderer`: runs its frame graph's passes on one device and reads the result back.

What a call encodes decides everything that follows from it: which passes ran (the
frame graph's order for the call, gpu/graph.py), the timestamp slots (one pair per
pass, in order), the read-backs (gpu/readback.py).  A Renderer may
be shared by threads: a lock serialises the GPU work (constants upload, encoding,
submission and read-back), so every call gets its own picture
(tests/gpu/test_threads.py); validation and mesh loading run outside it.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Sequence
from types import MappingProxyType

import numpy as np
import wgpu

from ..camera import Camera, Projection
from ..frustum import padded_camera
from ..gbuffer import check_layers, prepare_gbuffer, prepare_layer2, visible_radius
from ..params import LAYER_PROBE_SHARE, gpu_constants, guard_margin, layer_separation, resolution_factor
from ..scene import to_soup
from ..settings import Settings
from . import external
from .device import check_float_targets, request_device
from .graph import FrameGraph
from .passes import (
    SHADER_FORMS,
    BlurPass,
    DepthMipsPass,
    DownsamplePass,
    ExportPass,
    Frame,
    GBufferPass,
    GpuMesh,
    HbaoPass,
    ImportDepthPass,
    LayerPairPass,
    LayerProbePass,
    LinearizeDepthPass,
    NormalsPass,
    Pass,
    PeelPass,
    Pipelines,
    SharedLayouts,
    UpsamplePass,
    forced,
    params_buffer,
    shared_layouts,
    storage_textures,
)
from .readback import AOResult, PendingRender, Timestamps, _map, pass_times_ms, readback, timestamp_period
from .resources import Resources, pair_format
from .shaders import READS

__all__ = ["AOResult", "PendingRender", "Renderer", "pass_times_ms", "readback", "timestamp_period"]


def check_guard(settings: Settings, has_mesh: bool) -> None:
    """Settings.guard_band > 0 renders the mesh beyond the image: a G-buffer or texture
    from elsewhere holds nothing there (tests/gpu/test_guard_band.py::test_own_gbuffer_input_refuses_a_guard_band)."""
    if settings.guard_band > 0 and not has_mesh:
        raise ValueError(
            f"settings.guard_band={settings.guard_band:g} needs the mesh (Renderer.render / submit): a G-buffer or "
            "texture given to ao_from_gbuffer / encode_ao has no data beyond the image; use guard_band=0 (the "
            "presets high and ultra set one: Settings.preset('high', guard_band=0)), or pass "
            "a G-buffer larger by the margin you want on every side (its projection widened to match) and crop the AO"
        )


def upload_mesh(device, scene, max_buffer: int, lock) -> GpuMesh:
    """A mesh (anything `to_soup` accepts) in vertex and index buffers.  float64 world
    coordinates become float32 only relative to the mesh's own origin (its bounding-box
    centre), which the G-buffer pass folds into the view matrix in float64: a scene at
    1e7 renders as it does at 0 (tests/gpu/test_hard_cases.py::
    test_ao_is_invariant_to_a_world_offset)."""
    soup = to_soup(scene)
    origin = soup.bounds.mean(axis=0)
    v = np.ascontiguousarray(soup.vertices - origin, np.float32)
    f = np.ascontiguousarray(soup.faces, np.uint32).reshape(-1)
    if max(v.nbytes, f.nbytes) > max_buffer:
        raise ValueError(
            f"the mesh needs a {max(v.nbytes, f.nbytes)} B buffer; this device allows {max_buffer} B "
            "(max-buffer-size): split it or decimate it"
        )
    with lock:
        vb = device.create_buffer_with_data(data=v, usage=wgpu.BufferUsage.VERTEX, label="vertices")
        ib = device.create_buffer_with_data(data=f, usage=wgpu.BufferUsage.INDEX, label="indices")
    return GpuMesh(vb, ib, int(f.size), soup.bounds, tuple(soup.parts), origin, soup)


def shared_groups(device, layouts: SharedLayouts, t, params, params_full) -> tuple:
    """The shared group-0 bind groups of the compute passes for the textures `t`: the
    constants at the AO resolution with its view z, the full-resolution constants, and
    the AO-resolution constants alone."""

    def make(name, entries):
        return lambda: device.create_bind_group(layout=getattr(layouts, name), entries=entries, label=name)

    z = {"binding": 1, "resource": t.view(t.view_z_low)}
    work = make("compute", [{"binding": 0, "resource": {"buffer": params}}, z])
    full = make("params", [{"binding": 0, "resource": {"buffer": params_full}}])
    low = make("params", [{"binding": 0, "resource": {"buffer": params}}])
    return t.bind_groups.get("shared", work), t.bind_groups.get("params", full), t.bind_groups.get("params_low", low)


def probe_choice(frame: Frame, res: Resources) -> int:
    """Settings.layers = 'auto': the layers to march from the probe's counts (read back
    here, after the submission that made them): 2 where the share of surface texels
    that layer 2 darkens reaches params.LAYER_PROBE_SHARE, else 1."""
    buf, frame.probe = frame.probe, None
    try:
        surface, changed = (int(c) for c in _map(buf, 8).view(np.uint32))
    finally:
        res.release(buf)
    frame.layer_share = changed / surface if surface else 0.0
    return 2 if frame.layer_share >= LAYER_PROBE_SHARE else 1


def check_reads(reads) -> None:
    """Renderer(reads=...) is 'auto', 'sampled' or 'storage': TypeError / ValueError
    otherwise, before any GPU work."""
    allowed = ", ".join(map(repr, ("auto", *READS)))
    if not isinstance(reads, str):
        raise TypeError(f"reads must be a str ({allowed}), not {type(reads).__name__}")
    if reads != "auto" and reads not in READS:
        raise ValueError(f"reads must be one of {allowed}, not {reads!r}")


def resolve_reads(reads: str, adapter_info: dict) -> str:
    """Renderer(reads=...): 'sampled' or 'storage' as given, or for 'auto' the faster
    kind measured on the adapter's kind: 'storage' on a CPU adapter (lavapipe's storage
    loads are inline code: docs/performance.md has the times), 'sampled' on a GPU,
    the kind the published HBAO implementations read (no GPU measurement of the
    other yet); 'sampled' on wgpu's OpenGL backend (Renderer._storage_refused)."""
    check_reads(reads)
    if reads == "auto":
        cpu = adapter_info.get("adapter_type") == "CPU" and adapter_info.get("backend_type") != "OpenGL"
        return "storage" if cpu else "sampled"
    return reads


class Renderer:
    """HBAO on one wgpu device: the passes, their pipelines (built once per
    specialisation) and the resources they reuse across calls.

    `reads`: how the compute passes read their float textures per sample (view z, AO,
    the layer pair, the upsample's normals): as sampled textures ('sampled') or
    read-only storage textures ('storage'); 'auto' picks per adapter (resolve_reads),
    and 'sampled' where the device cannot run the storage form (Renderer._storage_refused:
    its stage limit, rg32float storage, wgpu's OpenGL backend); 'storage' on such a
    device is a ValueError.  The two read the same texel values, so the AO is the same bit for bit; only the
    time differs (tests/gpu/test_reads.py)."""

    def __init__(self, device: wgpu.GPUDevice | None = None, reads: str = "auto", forms: str = "auto"):
        check_reads(reads)
        if forms not in ("auto", *SHADER_FORMS):
            raise ValueError(f"forms must be one of 'auto', {', '.join(map(repr, SHADER_FORMS))}, not {forms!r}")
        d = self.device = device or request_device()
        self.reads = resolve_reads(reads, dict(d.adapter.info))
        cpu = dict(d.adapter.info).get("adapter_type") == "CPU"
        self._forms = forms if forms != "auto" else ("cpu" if cpu else "gpu")
        self.has_timestamps = "timestamp-query" in d.features
        self.timestamp_period_ns = timestamp_period(d) if self.has_timestamps else 1.0
        self.max_side = int(d.limits["max-texture-dimension-2d"])
        self.max_buffer = int(d.limits["max-buffer-size"])
        self.max_readback_bytes = self.max_buffer  # read-back tile size; a test lowers it
        check_float_targets(d)
        self.resources = Resources(d, pair_format(d))
        self._build_passes(d)
        if self.reads == "storage" and (why := self._storage_refused()):
            if reads == "storage":
                raise ValueError(f"reads='storage' cannot run on this device: {why}; use reads='sampled' or 'auto'")
            self.reads = "sampled"  # 'auto': storage reads do not fit this device
            self._build_passes(d)
        self._lock = threading.RLock()
        self._times = Timestamps(d, self.resources, len(self.graph)) if self.has_timestamps else None

    def _build_passes(self, d) -> None:
        """The frame graph's passes, their layouts and the pipeline cache for reads of kind
        self.reads.  The list's order is the declaration order the graph breaks ties with."""
        self.pipelines = Pipelines(d, self.reads)
        shared = shared_layouts(d, self.reads, self.resources.pair_format)
        hbao = self._hbao = HbaoPass(d, shared)
        hbao.form = self._forms
        linearize = LinearizeDepthPass(d, shared)
        self._gbuffer, self._upsample = GBufferPass(d, shared), UpsamplePass(d, shared)
        self.graph = FrameGraph(
            [
                self._gbuffer,
                linearize,  # a G-buffer from elsewhere
                LinearizeDepthPass(d, shared, 2, linearize),  # and its layer 2 (Settings.layers = 2)
                ImportDepthPass(d, shared),  # encode_ao's textures (gpu/external.py)
                NormalsPass(d, shared),
                DownsamplePass(d, shared),
                PeelPass(d, shared),
                DepthMipsPass(d, shared),
                LayerPairPass(d, shared),
                LayerProbePass(d, shared, hbao),  # Settings.layers = 'auto'
                hbao,
                BlurPass(d, shared),
                self._upsample,
                *(ExportPass(d, shared, fmt) for fmt in ExportPass.FORMATS),  # encode_ao's out texture
            ]
        )
        # the tile lists are measured to pay on lavapipe only: the GPU forms run over the image
        self._tiles = self._forms == "cpu"
        # constants at the AO resolution (HBAO, blur, upsample) and at full resolution
        # (depth linearisation); the same record when the AO runs at full resolution
        self._shared_layouts, self._params, self._params_full = shared, params_buffer(d), params_buffer(d)

    def _storage_refused(self) -> str | None:
        """Why storage reads cannot run on this device, or None where they can."""
        if dict(self.device.adapter.info).get("backend_type") == "OpenGL":
            return "wgpu's OpenGL backend compiles to GLSL, which takes no storage texture as a function argument"
        if self.resources.pair_format != "rg32float":
            return "the device cannot bind rg32float as a storage texture (the layer pair's format)"
        if self.storage_textures_needed > self.max_storage_textures:
            return (
                f"its passes bind up to {self.storage_textures_needed} storage textures in one compute stage, but the "
                f"device allows {self.max_storage_textures} (max-storage-textures-per-shader-stage; request a device "
                "with a higher limit)"
            )
        return None

    @property
    def max_storage_textures(self) -> int:
        """The device's max-storage-textures-per-shader-stage."""
        return int(self.device.limits["max-storage-textures-per-shader-stage"])

    @property
    def storage_textures_needed(self) -> int:
        """The most storage textures one of this renderer's passes binds in its compute stage."""
        passes: list[Pass] = [*self.graph.passes, self._hbao.tiles, self._upsample.tiles]
        return max(storage_textures(p) for p in passes)

    @property
    def forms(self) -> str:
        """The shader forms built (Renderer(forms=...)): 'cpu' (the march loops lavapipe runs
        fastest, and tile lists) or 'gpu' (one step loop, over the whole image); 'auto'
        picks 'cpu' on a CPU adapter.  The same AO either way (tests/gpu/test_forms.py)."""
        return self._forms

    @property
    def adapter_info(self) -> dict:
        return dict(self.device.adapter.info)

    @property
    def pipeline_builds(self) -> int:
        return self.pipelines.builds

    @property
    def compiled(self):
        """Read-only {(shader, constants): (WGSL source, override constants)} of the
        pipelines kept: what each one was compiled from."""
        return MappingProxyType(dict(self.pipelines.compiled.items()))

    @property
    def cull(self) -> bool:
        """Frustum-cull whole mesh parts in the G-buffer pass (on by default)."""
        return self._gbuffer.cull

    @cull.setter
    def cull(self, on: bool):
        self._gbuffer.cull = bool(on)

    @property
    def tiles(self) -> bool:
        """The HBAO pass, the blur and the upsample run only over the tiles that need their work
        (wgsl/tile_list.wgsl; on by default): off, over the whole image (the same AO, bit
        for bit)."""
        return self._tiles

    @tiles.setter
    def tiles(self, on: bool):
        self._tiles = bool(on)

    def force_constants(self, pass_name: str, **constants) -> contextlib.AbstractContextManager:
        """Within the `with` block, pipelines of `pass_name` ('hbao', 'blur', ...) are
        built with `constants` in place of what the settings give: for benchmarks and
        tests that measure what one switch adds (e.g. ROTATE=1 with the 'none' noise)."""
        return forced(self.pipelines, pass_name, constants)

    def check_size(self, width: int, height: int) -> None:
        if not (1 <= width <= self.max_side and 1 <= height <= self.max_side):
            raise ValueError(
                f"image size {width}x{height} is outside what this device allows: "
                f"each side must be in [1, {self.max_side}] (max-texture-dimension-2d)"
            )

    def upload(self, scene) -> GpuMesh:
        """Upload a mesh (anything `to_soup` accepts) to the device (upload_mesh)."""
        return scene if isinstance(scene, GpuMesh) else upload_mesh(self.device, scene, self.max_buffer, self._lock)

    def render(self, scene, camera: Camera, settings: Settings | None = None, intermediates: bool = False) -> AOResult:
        """Rasterise `scene` from `camera`, run HBAO and the blur, read back.

        scene: trimesh.Trimesh / Scene / path / list / TriangleSoup / GpuMesh.
        Returns an AOResult; `ao` is (camera.height, camera.width) float32 in [0, 1].
        """
        return self.submit(scene, camera, settings, intermediates).result()

    def submit(self, scene, camera: Camera, settings: Settings | None = None, intermediates: bool = False):
        """Like `render`, but returns a PendingRender as soon as the work is queued;
        `.result()` reads it back.  Submitting the next item before reading the last
        lets the GPU work while the CPU writes files (each submission copies its
        outputs into staging buffers of its own)."""
        t0 = time.perf_counter()
        settings = Settings.coerce(settings)
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a hbao_wgpu.Camera, got {type(camera).__name__}")
        self.check_size(camera.width, camera.height)
        check_layers(settings, True)
        settings = settings.for_size(camera.width, camera.height)  # resolution 'auto', before the guard band
        mesh = self.upload(scene)  # validates the mesh before any GPU work
        settings = settings.for_scene(float(np.linalg.norm(mesh.bounds[1] - mesh.bounds[0]) / 2))
        # Settings.guard_band: every pass runs on the image widened by `guard` pixels per side
        guard = guard_margin(settings, camera, mesh.bounds, self.max_side)
        camera = padded_camera(camera, guard)
        proj = Projection.from_camera(camera)
        return self._run(
            settings, proj, camera.width, camera.height, intermediates, t0, mesh=mesh, camera=camera, guard=guard
        )

    def render_gbuffer_input(
        self,
        normals=None,
        depth=None,
        projection=None,
        settings: Settings | None = None,
        intermediates: bool = False,
        depth2=None,
    ) -> AOResult:
        """HBAO on a G-buffer from elsewhere, or on depth alone (normals None: the normals
        pass derives them), with a second depth layer `depth2` for Settings.layers = 2;
        hbao_wgpu.ao_from_gbuffer documents the rules."""
        t0 = time.perf_counter()
        settings = Settings.coerce(settings)
        check_layers(settings, False, depth2 is not None)
        g, proj = prepare_gbuffer(normals, depth, projection, settings.depth_encoding)
        settings = settings.for_scene(visible_radius(g, proj, settings.depth_encoding))
        g2 = None
        if depth2 is not None:
            g2 = prepare_layer2(depth2, g, proj, settings.depth_encoding, layer_separation(settings))
        elif settings.layers == "auto":
            settings = settings.replace(layers=1)  # no second layer to probe
        h, w = g.shape[:2]
        self.check_size(w, h)
        settings = settings.for_size(w, h)  # resolution 'auto'
        return self._run(settings, proj, w, h, intermediates, t0, gbuffer=(g, g2), derive=normals is None).result()

    def encode_ao(
        self, encoder, depth, projection, out, normals=None, settings=None, depth_kind="webgpu", depth2=None
    ) -> list:
        """HBAO of wgpu textures on this renderer's device (Renderer(device=theirs)), written
        into `out` and recorded into `encoder` (None: a new one, submitted here); no read-back.
        depth, projection, out, normals, depth_kind, depth2 (the second layer, Settings.layers
        = 2): hbao_wgpu/gpu/external.py has the rules.  Returns the dispatch names."""
        return external.encode_ao(self, encoder, depth, projection, out, normals, settings, depth_kind, depth2)

    def _run(
        self, settings, proj, w, h, intermediates, t0, mesh=None, camera=None, gbuffer=None, derive=False, guard=0
    ) -> PendingRender:
        """The tail both read-back entry points share: the frame's passes, encoding, read-back
        copies and submission, under the lock.  gbuffer: (layer 1, layer 2 or None)."""
        auto = settings.layers == "auto"
        with self._lock:
            enc = self.device.create_command_encoder(label="hbao-wgpu")
            marched = settings.replace(layers=2) if auto else settings  # 'auto' peels, then probes
            frame = self._begin(
                enc, marched, proj, w, h, mesh=mesh, camera=camera, derive_normals=derive, guard=guard, probing=auto
            )
            t = frame.targets
            g1, g2 = gbuffer if gbuffer is not None else (None, None)  # G-buffers from elsewhere
            for data, tex in ((g1, t.gbuffer), (g2, t.layer2.gbuffer if g2 is not None else None)):
                if data is not None:
                    self.device.queue.write_texture({"texture": tex}, data, {"bytes_per_row": w * 16}, (w, h, 1))
            passes = self._encode(enc, frame, until="layer_probe" if auto else None)
            if auto:  # the probe's counts decide the layers the rest of the frame marches
                self.device.queue.submit([enc.finish()])
                enc = self.device.create_command_encoder(label="hbao-wgpu after the layer probe")
                frame.settings = settings.replace(layers=probe_choice(frame, self.resources))
                frame.probing = False
                passes += self._encode(enc, frame, done=passes)
            read = lambda tex, texel_bytes, channels, inset=0: readback(
                enc, self.resources, tex, texel_bytes, channels, self.max_readback_bytes, inset
            )
            reads = {"ao": read(frame.source(None, "ao"), 4, 1, guard)}  # the image only; intermediates come whole
            if intermediates:
                reads["raw_ao"], reads["gbuffer"] = read(t.ao[0], 4, 1), read(t.gbuffer, 16, 4)
                if frame.settings.layers == 2:  # the peel's at the AO resolution, a given one at full
                    reads["gbuffer2"] = read(t.layer2.gbuffer_low if mesh is not None else t.layer2.gbuffer, 16, 4)
            query = self._times.resolve(enc, len(passes)) if self._times else None
            self.device.queue.submit([enc.finish()])
            return PendingRender(self, frame, reads, query, [p.name for p in passes], t0)

    def begin_frame(self, enc, camera: Camera, settings: Settings | None = None) -> Frame:
        """The Frame a render of `camera` with `settings` would run on (its textures, as the
        last call at this size left them, its bind groups and constants, copied into place
        by `enc`), for a tool that records its own dispatches over them (the gather
        ceiling, benchmarks/gather_ceiling.py).  Hold no other call meanwhile."""
        settings = Settings.coerce(settings)
        proj = Projection.from_camera(camera)
        return self._begin(enc, settings, proj, camera.width, camera.height, camera=camera)

    def _begin(self, enc, settings, proj, w, h, **frame_kw) -> Frame:
        """A frame's textures, bind groups and constants (the caller holds the lock).  The
        constants are copied into place by `enc` itself, so each recording carries its own
        even when several wait in one encoder before a submit
        (tests/gpu/test_texture_api.py::test_two_calls_in_one_encoder_keep_their_own_constants)."""
        check_guard(settings, frame_kw.get("mesh") is not None)  # before any GPU work (encode_ao too)
        settings = settings.for_size(w, h)  # the entry points resolved 'auto' already; direct callers here
        f = resolution_factor(settings)
        t = self.resources.targets_for(w, h, f)
        frame = Frame(settings, t, proj=proj, tiles=self._tiles, graph=self.graph, **frame_kw)
        frame.shared_group, frame.params_group, frame.low_params_group = shared_groups(
            self.device, self._shared_layouts, t, self._params, self._params_full
        )
        for buf, factor in ((self._params, f), (self._params_full, 1)):
            data = gpu_constants(settings, proj, w, h, factor).tobytes()
            src = self.device.create_buffer_with_data(data=data, usage=wgpu.BufferUsage.COPY_SRC, label="params upload")
            enc.copy_buffer_to_buffer(src, 0, buf, 0, len(data))
        return frame

    def _encode(self, enc, frame: Frame, until: str | None = None, done: Sequence = ()) -> list:
        """The frame graph's passes for `frame`, timed (FrameGraph.encode)."""
        slot = self._times.writes if self._times else None
        return self.graph.encode(enc, frame, self.pipelines, self.resources, slot, until, done)
