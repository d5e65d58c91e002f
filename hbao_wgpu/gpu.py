"""The wgpu pipeline: G-buffer render pass, HBAO and blur compute passes.

A `Renderer` owns one device; it creates pipelines once per specialisation key
and textures once per image size, and reuses both across calls.
"""

from __future__ import annotations

import importlib.resources
import time
from dataclasses import dataclass, field
from functools import cache
from types import MappingProxyType

import numpy as np
import wgpu
from pyglm import glm

from .camera import Camera
from .noise import noise_texture
from .params import DEPTH_CODE, PARAMS_DTYPE, Projection, blur_plan, gpu_constants, hbao_constants
from .scene import to_soup
from .settings import Settings

NOISE_SIZE = 64
WORKGROUP = 8  # matches @workgroup_size(8, 8); a multiple of lavapipe's subgroup size
MAX_SIZES = 4  # image sizes whose textures are kept (least recently used are released)


def _shader_dir():
    """The shaders: inside the installed package (hbao_wgpu/wgsl), or the top-level
    wgsl/ folder of a source checkout (the package imported from the repository)."""
    packaged = importlib.resources.files("hbao_wgpu") / "wgsl"
    if packaged.is_dir():
        return packaged
    return importlib.resources.files("hbao_wgpu").joinpath("..", "wgsl")


@cache
def shader_source(name: str) -> str:
    """WGSL source of a pass (compute passes get wgsl/common.wgsl in front)."""
    root = _shader_dir()
    text = (root / f"{name}.wgsl").read_text()
    if name != "gbuffer":
        text = (root / "common.wgsl").read_text() + "\n" + text
    return text


def request_device(adapter=None) -> wgpu.GPUDevice:
    """A device on the preferred adapter, with timestamp queries where supported and
    the adapter's full 2-D texture size limit."""
    adapter = adapter or wgpu.gpu.request_adapter_sync(power_preference="high-performance")
    if adapter is None:
        raise RuntimeError(
            "no wgpu adapter found: install a Vulkan driver (Debian: apt-get install mesa-vulkan-drivers)"
        )
    if adapter.info.get("backend_type") == "OpenGL":
        # wgpu's fallback without Vulkan: its downlevel limits cannot render to rgba32float.
        raise RuntimeError(
            f"only an OpenGL adapter was found ({adapter.info.get('device')}); hbao-wgpu needs "
            "Vulkan, Metal or D3D12: install a Vulkan driver (Debian: apt-get install mesa-vulkan-drivers)"
        )
    features = [f for f in ("timestamp-query",) if f in adapter.features]
    limits = {"max-texture-dimension-2d": adapter.limits["max-texture-dimension-2d"]}
    return adapter.request_device_sync(required_features=features, required_limits=limits, label="hbao-wgpu")


def mat4_bytes(m) -> bytes:
    """A PyGLM matrix (float or double) as WGSL mat4x4<f32> bytes (column-major)."""
    with np.errstate(under="ignore"):  # entries like 1e-88 (rounding in lookAt) become 0 in float32
        return np.ascontiguousarray(np.array(m, dtype=np.float64).T, dtype=np.float32).tobytes()


def proj_reversed_z(camera: Camera):
    """The rasterizer's projection: reversed Z (near -> depth 1, far -> 0, clip z in
    [0, w]), i.e. glm.perspectiveZO with near and far swapped.  float32 depth then keeps
    its relative precision all the way to far: with the conventional matrix a surface
    within eps32 * far / near of the far plane rounds past it and is clipped (at
    far/near = 1e4 a floor at 0.9999 far vanished), and distant surfaces z-fight."""
    return glm.perspectiveZO(camera.fov_y, camera.aspect, camera.far, camera.near)


def camera_block(camera: Camera) -> bytes:
    """The `Camera` uniform of wgsl/gbuffer.wgsl: view, proj_zo (reversed Z), proj_gl."""
    return b"".join(mat4_bytes(m) for m in (camera.view_matrix(), proj_reversed_z(camera), camera.proj_gl()))


def aabb_in_frustum(bounds, camera: Camera) -> bool:
    """False only when the box (2, 3) lies wholly outside one plane of the camera's
    clip volume (WebGPU: -w <= x, y <= w, 0 <= z <= w); conservative, so a part that
    may cover a pixel is always drawn."""
    lo, hi = np.asarray(bounds, np.float64)
    corners = np.array(
        [[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2], 1.0] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    m = np.array(proj_reversed_z(camera), np.float64) @ camera.view_np()  # the rasterizer's matrix: float32
    # rounding of the conventional one put surfaces near far beyond w (culled at far/near 1e7)
    c = corners @ m.T
    x, y, z, w = c.T
    outside = np.all(x < -w) or np.all(x > w) or np.all(y < -w) or np.all(y > w) or np.all(z < 0) or np.all(z > w)
    return not outside


_default_renderer = None


def default_renderer() -> Renderer:
    """The process-wide Renderer (one device), created on first use."""
    global _default_renderer
    if _default_renderer is None:
        _default_renderer = Renderer()
    return _default_renderer


@dataclass
class AOResult:
    """What a render gives back.

    ao: (H, W) float32 in [0, 1], 1 = unoccluded (after the blur).
    raw_ao: (H, W) float32, the HBAO pass output before the blur (if requested).
    gbuffer: (H, W, 4) float32, view normal xyz + encoded depth (if requested).
    times_ms: GPU time per pass in ms (timestamp queries) when the adapter has
      them, else None; keys 'gbuffer', 'hbao', 'blur'.
    wall_ms: wall time of the whole call, ms.
    passes: the list of dispatched passes, in order.
    draws: draw_indexed calls of the G-buffer pass (mesh parts left after frustum culling).
    """

    ao: np.ndarray
    raw_ao: np.ndarray | None = None
    gbuffer: np.ndarray | None = None
    times_ms: dict | None = None
    wall_ms: float = 0.0
    passes: list = field(default_factory=list)
    draws: int = 0


def _check_settings(settings) -> Settings:
    if settings is None:
        return Settings()
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be a hbao_wgpu.Settings (or None for the defaults), got "
            f"{type(settings).__name__}; e.g. Settings(radius=1.0) or Settings.preset('high')"
        )
    return settings


class PendingRender:
    """A render queued on the GPU (Renderer.submit); `result()` reads it back once."""

    def __init__(self, renderer, reads, query, passes, draws, t0, blur_ran, gpass_ran):
        self._r, self._reads, self._query = renderer, reads, query
        self._passes, self._draws, self._t0 = passes, draws, t0
        self._blur_ran, self._gpass_ran = blur_ran, gpass_ran
        self._result = None

    def _read(self, buf, nbytes):
        buf.map_sync(wgpu.MapMode.READ)
        try:
            return np.frombuffer(buf.read_mapped(0, nbytes, copy=True), np.uint8)
        finally:
            buf.unmap()

    def result(self) -> AOResult:
        """Wait for the GPU and return the AOResult (the same object on later calls)."""
        if self._result is None:
            try:
                self._result = self._read_all()
            finally:  # the staging buffers go back to the pool whatever happened
                bufs = [r[0] for r in self._reads.values()] + ([self._query] if self._query is not None else [])
                for buf in bufs:
                    self._r._release_staging(buf)
                self._reads, self._query = {}, None
        return self._result

    def _read_all(self) -> AOResult:
        arrays = {}
        for name, (buf, w, h, bpr, texel_bytes, channels) in self._reads.items():
            rows = self._read(buf, bpr * h).reshape(h, bpr)[:, : w * texel_bytes]
            a = np.ascontiguousarray(rows).view(np.float32)
            arrays[name] = a.reshape(h, w) if channels == 1 else a.reshape(h, w, channels)
        res = AOResult(
            ao=arrays["ao"],
            raw_ao=arrays.get("raw_ao"),
            gbuffer=arrays.get("gbuffer"),
            passes=self._passes,
            draws=self._draws,
        )
        if self._query is not None:
            q = self._read(self._query, 48).view(np.uint64).astype(np.float64)
            # wgpu-native reports timestamps already in nanoseconds.
            ms = lambda i: max(q[2 * i + 1] - q[2 * i], 0.0) / 1e6
            res.times_ms = {
                "gbuffer": ms(0) if self._gpass_ran else 0.0,
                "hbao": ms(1),
                "blur": ms(2) if self._blur_ran else 0.0,
            }
        res.wall_ms = (time.perf_counter() - self._t0) * 1e3
        return res


@dataclass
class GpuMesh:
    """A mesh uploaded to the device (vertex and index buffers)."""

    vertex_buffer: object
    index_buffer: object
    index_count: int
    bounds: np.ndarray
    parts: tuple = ()  # ((first_face, face_count, bounds (2, 3)), ...) for frustum culling


class _Targets:
    """Textures of one image size: G-buffer, depth, raw AO and two blur buffers."""

    def __init__(self, device, width, height):
        usage = wgpu.TextureUsage
        size = (width, height, 1)
        self.gbuffer = device.create_texture(
            size=size,
            format="rgba32float",
            label="gbuffer",
            usage=usage.RENDER_ATTACHMENT | usage.TEXTURE_BINDING | usage.COPY_SRC | usage.COPY_DST,
        )
        self.depth = device.create_texture(
            size=size, format="depth32float", usage=usage.RENDER_ATTACHMENT, label="zbuffer"
        )
        ao_usage = usage.STORAGE_BINDING | usage.TEXTURE_BINDING | usage.COPY_SRC
        self.zbuf = device.create_texture(size=size, format="r32float", usage=ao_usage, label="view_z")
        self.ao = [
            device.create_texture(size=size, format="r32float", usage=ao_usage, label=f"ao{i}") for i in range(3)
        ]
        self.views = {}

    def view(self, tex):
        key = id(tex)
        if key not in self.views:
            self.views[key] = tex.create_view()
        return self.views[key]


class Renderer:
    """HBAO on one wgpu device.  Pipelines are built once per specialisation key and
    cached; textures are created once per image size; `pipeline_builds` counts builds."""

    def __init__(self, device: wgpu.GPUDevice | None = None):
        self.device = device or request_device()
        self.has_timestamps = "timestamp-query" in self.device.features
        self.max_side = int(self.device.limits["max-texture-dimension-2d"])
        self.pipeline_builds = 0
        self.cull = True  # frustum-cull whole mesh parts in the G-buffer pass
        self._pipelines: dict = {}
        self._modules: dict = {}
        self._compiled: dict = {}
        self._targets: dict = {}
        self._noise: dict = {}
        d = self.device
        self._cam_buffer = d.create_buffer(size=3 * 64, usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST)
        self._params_buffer = d.create_buffer(
            size=PARAMS_DTYPE.itemsize, usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST
        )
        self._kernel_buffers: dict = {}
        self._staging_pool: dict = {}  # nbytes -> free MAP_READ buffers
        self._query_set = None
        if self.has_timestamps:
            self._query_set = d.create_query_set(type="timestamp", count=2 * 3)
            self._query_buffer = d.create_buffer(
                size=8 * 6, usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC
            )
        self._layouts = self._make_layouts()

    # ------------------------------------------------------------ info
    @property
    def adapter_info(self) -> dict:
        return dict(self.device.adapter.info)

    # ------------------------------------------------------------ layouts
    def _make_layouts(self):
        d, S = self.device, wgpu.ShaderStage
        unf = {"sample_type": "unfilterable-float", "view_dimension": "2d"}
        store = {"access": "write-only", "format": "r32float", "view_dimension": "2d"}
        uni = {"type": "uniform"}
        gb = d.create_bind_group_layout(entries=[{"binding": 0, "visibility": S.VERTEX | S.FRAGMENT, "buffer": uni}])
        # hbao and blur: constants (Params / Kernel), G-buffer, a second texture (noise /
        # source AO), the output AO; the bilateral blur adds Params.
        compute_entries = [
            {"binding": 0, "visibility": S.COMPUTE, "buffer": uni},
            {"binding": 1, "visibility": S.COMPUTE, "texture": unf},
            {"binding": 2, "visibility": S.COMPUTE, "texture": unf},
            {"binding": 3, "visibility": S.COMPUTE, "storage_texture": store},
        ]
        compute = d.create_bind_group_layout(entries=compute_entries)
        hbao = d.create_bind_group_layout(
            entries=compute_entries + [{"binding": 4, "visibility": S.COMPUTE, "texture": unf}]
        )  # linear view z
        bb = d.create_bind_group_layout(
            entries=compute_entries + [{"binding": 4, "visibility": S.COMPUTE, "buffer": uni}]
        )
        lin = d.create_bind_group_layout(
            entries=compute_entries[:2] + [{"binding": 2, "visibility": S.COMPUTE, "storage_texture": store}]
        )
        return {"gbuffer": gb, "hbao": hbao, "blur": compute, "bilateral_blur": bb, "linearize_depth": lin}

    # ------------------------------------------------------------ pipelines
    def _pipeline(self, name: str, constants: dict):
        key = (name, tuple(sorted(constants.items())))
        pipe = self._pipelines.get(key)
        if pipe is not None:
            return pipe
        d = self.device
        if name not in self._modules:  # one module per shader; pipelines differ only in constants
            self._modules[name] = (
                d.create_shader_module(code=shader_source(name), label=name),
                d.create_pipeline_layout(bind_group_layouts=[self._layouts[name]]),
            )
        module, layout = self._modules[name]
        if name == "gbuffer":
            pipe = d.create_render_pipeline(
                layout=layout,
                label=name,
                vertex={
                    "module": module,
                    "entry_point": "vs_main",
                    "constants": constants,
                    "buffers": [
                        {
                            "array_stride": 12,
                            "step_mode": "vertex",
                            "attributes": [{"format": "float32x3", "offset": 0, "shader_location": 0}],
                        }
                    ],
                },
                primitive={"topology": "triangle-list", "cull_mode": "none"},
                depth_stencil={"format": "depth32float", "depth_write_enabled": True, "depth_compare": "greater"},
                fragment={
                    "module": module,
                    "entry_point": "fs_main",
                    "constants": constants,
                    "targets": [{"format": "rgba32float"}],
                },
            )
        else:
            pipe = d.create_compute_pipeline(
                layout=layout, label=name, compute={"module": module, "entry_point": "main", "constants": constants}
            )
        self._pipelines[key] = pipe
        self._compiled[key] = (shader_source(name), dict(constants))
        self.pipeline_builds += 1
        return pipe

    @property
    def compiled(self):
        """Read-only {specialisation key: (WGSL source, override constants)} of every
        pipeline built so far: what each one was compiled from."""
        return MappingProxyType(self._compiled)

    # ------------------------------------------------------------ resources
    def _targets_for(self, width, height) -> _Targets:
        """The textures of this size, created once; only the MAX_SIZES most recently
        used sizes are kept (a batch or a sweep over many sizes stays bounded)."""
        key = (width, height)
        t = self._targets.pop(key, None)
        if t is None:
            t = _Targets(self.device, width, height)
        self._targets[key] = t  # most recent last
        while len(self._targets) > MAX_SIZES:
            # dropped, not destroyed: a queued submission may still use them
            self._targets.pop(next(iter(self._targets)))
        return t

    def _noise_view(self, kind: str, seed: int):
        key = (kind, seed)
        if key not in self._noise:
            data = np.ascontiguousarray(noise_texture(kind, NOISE_SIZE, seed), dtype=np.float32)
            tex = self.device.create_texture(
                size=(NOISE_SIZE, NOISE_SIZE, 1),
                format="rgba32float",
                usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
            )
            self.device.queue.write_texture(
                {"texture": tex}, data, {"bytes_per_row": NOISE_SIZE * 16}, (NOISE_SIZE, NOISE_SIZE, 1)
            )
            self._noise[key] = tex.create_view()
        return self._noise[key]

    def _kernel_buffer(self, half_weights: np.ndarray):
        key = tuple(np.round(half_weights, 12))
        buf = self._kernel_buffers.get(key)
        if buf is None:
            w = np.zeros(64, dtype=np.float32)
            w[: len(half_weights)] = half_weights
            buf = self.device.create_buffer_with_data(data=w, usage=wgpu.BufferUsage.UNIFORM)
            self._kernel_buffers[key] = buf
        return buf

    def upload(self, scene) -> GpuMesh:
        """Upload a mesh (anything `to_soup` accepts) to the device."""
        if isinstance(scene, GpuMesh):
            return scene
        soup = to_soup(scene)
        d = self.device
        vb = d.create_buffer_with_data(
            data=np.ascontiguousarray(soup.vertices, np.float32), usage=wgpu.BufferUsage.VERTEX
        )
        ib = d.create_buffer_with_data(
            data=np.ascontiguousarray(soup.faces, np.uint32).reshape(-1), usage=wgpu.BufferUsage.INDEX
        )
        mesh = GpuMesh(vb, ib, int(soup.faces.size), soup.bounds, tuple(soup.parts))
        return mesh

    def check_size(self, width: int, height: int):
        if not (1 <= width <= self.max_side and 1 <= height <= self.max_side):
            raise ValueError(
                f"image size {width}x{height} is outside what this device allows: "
                f"each side must be in [1, {self.max_side}] (max-texture-dimension-2d)"
            )

    # ------------------------------------------------------------ passes
    def _ts(self, i):
        if not self.has_timestamps:
            return None
        return {
            "query_set": self._query_set,
            "beginning_of_pass_write_index": 2 * i,
            "end_of_pass_write_index": 2 * i + 1,
        }

    def _encode_gbuffer(self, enc, mesh: GpuMesh, camera: Camera, settings: Settings, t: _Targets):
        self.device.queue.write_buffer(self._cam_buffer, 0, camera_block(camera))
        pipe = self._pipeline("gbuffer", {"DEPTH_ENCODING": DEPTH_CODE[settings.depth_encoding]})
        bg = self.device.create_bind_group(
            layout=self._layouts["gbuffer"], entries=[{"binding": 0, "resource": {"buffer": self._cam_buffer}}]
        )
        rp = enc.begin_render_pass(
            color_attachments=[
                {"view": t.view(t.gbuffer), "clear_value": (0, 0, 0, 1), "load_op": "clear", "store_op": "store"}
            ],
            depth_stencil_attachment={
                "view": t.view(t.depth),
                "depth_clear_value": 0.0,  # reversed Z: 0 is far
                "depth_load_op": "clear",
                "depth_store_op": "store",
            },
            timestamp_writes=self._ts(0),
            label="gbuffer",
        )
        rp.set_pipeline(pipe)
        rp.set_bind_group(0, bg)
        rp.set_vertex_buffer(0, mesh.vertex_buffer)
        rp.set_index_buffer(mesh.index_buffer, "uint32")
        draws = 0
        for first, count, bounds in mesh.parts or ((0, mesh.index_count // 3, mesh.bounds),):
            if self.cull and not aabb_in_frustum(bounds, camera):
                continue  # no pixel of this part can be drawn: skip its vertices entirely
            rp.draw_indexed(3 * count, 1, 3 * first)
            draws += 1
        rp.end()
        return draws

    def _encode_ao(self, enc, settings: Settings, t: _Targets, width: int, height: int) -> tuple[list, object]:
        """The HBAO compute pass (depth linearisation, then HBAO) and the blur compute
        pass (its dispatches in order); returns (dispatch names, texture with the final
        AO).  Dispatches within a pass see each other's writes (each dispatch is its own
        usage scope), and each pass has one timestamp pair."""
        groups = ((width + WORKGROUP - 1) // WORKGROUP, (height + WORKGROUP - 1) // WORKGROUP, 1)
        gview, zview = t.view(t.gbuffer), t.view(t.zbuf)
        consts = hbao_constants(settings, NOISE_SIZE)
        dispatches = [  # (name, shader, pipeline, bind group entries)
            (
                "linearize_depth",
                "linearize_depth",
                self._pipeline("linearize_depth", {"DEPTH_ENCODING": consts["DEPTH_ENCODING"]}),
                [
                    {"binding": 0, "resource": {"buffer": self._params_buffer}},
                    {"binding": 1, "resource": gview},
                    {"binding": 2, "resource": zview},
                ],
            ),
            (
                "hbao",
                "hbao",
                self._pipeline("hbao", consts),
                [
                    {"binding": 0, "resource": {"buffer": self._params_buffer}},
                    {"binding": 1, "resource": gview},
                    {"binding": 2, "resource": self._noise_view(settings.noise, settings.noise_seed)},
                    {"binding": 3, "resource": t.view(t.ao[0])},
                    {"binding": 4, "resource": zview},
                ],
            ),
        ]
        self._encode_pass(enc, "hbao", 1, dispatches, groups)
        names = [d_[0] for d_ in dispatches]
        src, free = t.ao[0], [t.ao[1], t.ao[2]]
        dispatches = []
        for i, (shader, axis, w) in enumerate(blur_plan(settings)):
            dst = free[i % 2]
            entries = [
                {"binding": 0, "resource": {"buffer": self._kernel_buffer(w)}},
                {"binding": 1, "resource": zview},
                {"binding": 2, "resource": t.view(src)},
                {"binding": 3, "resource": t.view(dst)},
            ]
            if shader == "bilateral_blur":
                entries.append({"binding": 4, "resource": {"buffer": self._params_buffer}})
            dispatches.append(
                (
                    f"{shader}_{'xy'[axis]}",
                    shader,
                    self._pipeline(shader, {"AXIS": axis, "RADIUS": len(w) - 1}),
                    entries,
                )
            )
            src = dst
        if dispatches:
            self._encode_pass(enc, "blur", 2, dispatches, groups)
        return names + [d_[0] for d_ in dispatches], src

    def _encode_pass(self, enc, label, ts_index, dispatches, groups):
        """One compute pass running `dispatches` [(name, shader, pipeline, entries)] in order."""
        cp = enc.begin_compute_pass(timestamp_writes=self._ts(ts_index), label=label)
        for _, shader, pipe, entries in dispatches:
            cp.set_pipeline(pipe)
            cp.set_bind_group(0, self.device.create_bind_group(layout=self._layouts[shader], entries=entries))
            cp.dispatch_workgroups(*groups)
        cp.end()

    def _staging(self, nbytes: int):
        """A MAP_READ buffer of nbytes from the pool (returned by PendingRender.result)."""
        free = self._staging_pool.get(nbytes)
        if free:
            return free.pop()
        return self.device.create_buffer(size=nbytes, usage=wgpu.BufferUsage.MAP_READ | wgpu.BufferUsage.COPY_DST)

    def _release_staging(self, buf):
        """Return a staging buffer to the pool (at most 4 per size, 2 * MAX_SIZES sizes)."""
        free = self._staging_pool.setdefault(buf.size, [])
        if len(free) < 4 and len(self._staging_pool) <= 2 * MAX_SIZES + 1:
            free.append(buf)
        else:
            buf.destroy()

    def _encode_readback(self, enc, tex, width, height, texel_bytes, channels):
        """Copy a texture into a staging buffer (rows padded to 256 bytes)."""
        bpr = -(-width * texel_bytes // 256) * 256
        buf = self._staging(bpr * height)
        enc.copy_texture_to_buffer(
            {"texture": tex},
            {"buffer": buf, "offset": 0, "bytes_per_row": bpr, "rows_per_image": height},
            (width, height, 1),
        )
        return (buf, width, height, bpr, texel_bytes, channels)

    def _submit(self, enc, passes, final_tex, t, width, height, intermediates, t0, blur_ran, gpass_ran, draws=0):
        reads = {"ao": self._encode_readback(enc, final_tex, width, height, 4, 1)}
        if intermediates:
            reads["raw_ao"] = self._encode_readback(enc, t.ao[0], width, height, 4, 1)
            reads["gbuffer"] = self._encode_readback(enc, t.gbuffer, width, height, 16, 4)
        query = None
        if self.has_timestamps:
            enc.resolve_query_set(self._query_set, 0, 6, self._query_buffer, 0)
            query = self._staging(48)
            enc.copy_buffer_to_buffer(self._query_buffer, 0, query, 0, 48)
        self.device.queue.submit([enc.finish()])
        return PendingRender(self, reads, query, passes, draws, t0, blur_ran, gpass_ran)

    # ------------------------------------------------------------ public
    def render(self, scene, camera: Camera, settings: Settings | None = None, intermediates: bool = False) -> AOResult:
        """Rasterise `scene` from `camera`, run HBAO and the blur, read back.

        scene: trimesh.Trimesh / Scene / path / list / TriangleSoup / GpuMesh.
        Returns an AOResult; `ao` is (camera.height, camera.width) float32 in [0, 1].
        """
        return self.submit(scene, camera, settings, intermediates).result()

    def submit(
        self, scene, camera: Camera, settings: Settings | None = None, intermediates: bool = False
    ) -> PendingRender:
        """Like `render`, but returns as soon as the work is queued on the GPU; call
        `.result()` on the returned PendingRender to read it back.  Submitting the
        next item before reading the previous one lets the GPU work while the CPU
        reads back and writes files (the results stay valid: each submission copies
        its outputs into staging buffers of its own)."""
        t0 = time.perf_counter()
        settings = _check_settings(settings)
        if not isinstance(camera, Camera):
            raise ValueError(f"camera must be a hbao_wgpu.Camera, got {type(camera).__name__}")
        self.check_size(camera.width, camera.height)
        proj = Projection.from_camera(camera)  # a far/near float32 cannot hold: ValueError, no GPU work yet
        mesh = self.upload(scene)  # validates the mesh before any GPU work
        w, h = camera.width, camera.height
        t = self._targets_for(w, h)
        params = gpu_constants(settings, proj, w, h)
        self.device.queue.write_buffer(self._params_buffer, 0, params.tobytes())
        enc = self.device.create_command_encoder(label="hbao-wgpu")
        draws = self._encode_gbuffer(enc, mesh, camera, settings, t)
        passes, final = self._encode_ao(enc, settings, t, w, h)
        return self._submit(
            enc,
            ["gbuffer"] + passes,
            final,
            t,
            w,
            h,
            intermediates,
            t0,
            blur_ran=len(passes) > 2,
            gpass_ran=True,
            draws=draws,
        )  # beyond linearize + hbao

    def render_gbuffer_input(
        self,
        normals: np.ndarray,
        depth: np.ndarray,
        projection,
        settings: Settings | None = None,
        intermediates: bool = False,
    ) -> AOResult:
        """HBAO on a G-buffer from elsewhere.

        normals: (H, W, 3) view-space unit normals facing the camera (OpenGL view
          space: camera looks down -z); zero vectors mark background.
        depth: (H, W) encoded as `settings.depth_encoding` says ('ogl': the seed's
          NDC depth in [0, 1]; 'linear': positive view distance -z).
        projection: a `Projection`, a `Camera`, or a (4, 4) OpenGL perspective matrix.
        """
        t0 = time.perf_counter()
        settings = _check_settings(settings)
        normals = np.asarray(normals, np.float32)
        depth = np.asarray(depth, np.float32)
        if normals.ndim != 3 or normals.shape[2] != 3:
            raise ValueError(f"normals must be (H, W, 3), got shape {normals.shape}")
        if depth.shape != normals.shape[:2]:
            raise ValueError(f"depth must be (H, W) = {normals.shape[:2]}, got shape {depth.shape}")
        if not (np.all(np.isfinite(normals)) and np.all(np.isfinite(depth))):
            raise ValueError("normals and depth must be finite (mark background with a zero normal)")
        if isinstance(projection, Camera):
            projection = Projection.from_camera(projection)
        elif not isinstance(projection, Projection):
            projection = Projection.from_matrix(projection)
        h, w = depth.shape
        self.check_size(w, h)
        t = self._targets_for(w, h)
        g = np.concatenate([normals, depth[..., None]], axis=-1)
        self.device.queue.write_texture(
            {"texture": t.gbuffer}, np.ascontiguousarray(g), {"bytes_per_row": w * 16}, (w, h, 1)
        )
        self.device.queue.write_buffer(self._params_buffer, 0, gpu_constants(settings, projection, w, h).tobytes())
        enc = self.device.create_command_encoder(label="hbao-wgpu")
        passes, final = self._encode_ao(enc, settings, t, w, h)
        return self._submit(
            enc, passes, final, t, w, h, intermediates, t0, blur_ran=len(passes) > 2, gpass_ran=False
        ).result()
