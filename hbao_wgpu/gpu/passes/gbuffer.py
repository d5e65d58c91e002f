"""The G-buffer render passes: layer 1 (GBufferPass) and the depth-peeled layer 2 (PeelPass)."""

from __future__ import annotations

import numpy as np
import wgpu

from ...facing import vertex_orientation
from ...params import (
    DEPTH_CODE,
    layer_separation,
)
from ..raster_camera import aabb_in_frustum, camera_block
from ..resources import Targets
from .base import (
    VERTEX_POSITIONS,
    Binding,
    Frame,
    GpuMesh,
    Pass,
    S,
    SharedLayouts,
)


class GBufferPass(Pass):
    """Rasterise the mesh: view-space face normal and encoded depth per pixel, and the
    view z the compute passes read (a second colour target: a mesh render has no
    depth-linearisation pass)."""

    name = shader = "gbuffer"
    projected = True
    group0 = None
    bindings: tuple[Binding, ...] = (Binding("cam", "uniform", "Camera", visibility=S.VERTEX | S.FRAGMENT),)
    writes: tuple[str, ...] = ("depth", "normals", "view_z")

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self.camera_buffer = device.create_buffer(
            size=3 * 64, usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST, label="camera"
        )
        self.cull = True  # frustum-cull whole mesh parts

    def runs(self, frame):
        return frame.mesh is not None

    vertex_entry, fragment_entry = "vs_main", "fs_main"

    def vertex_layouts(self) -> list:
        """The vertex buffers the pipeline reads: float32x3 positions at location 0."""
        return [VERTEX_POSITIONS]

    def set_vertex_buffers(self, rp, mesh: GpuMesh) -> None:
        rp.set_vertex_buffer(0, mesh.vertex_buffer)

    def constants(self, settings):
        return {"DEPTH_ENCODING": DEPTH_CODE[settings.depth_encoding]}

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
        return self.bind(frame, cam=self.camera_buffer)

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
    bindings = (
        Binding("cam", "uniform", "Camera", visibility=S.VERTEX | S.FRAGMENT),
        # layer 1's view z at the AO resolution (DownsamplePass, before this pass): texel i is
        # full-resolution texel f*i, the one whose centre this pass's texel i samples
        Binding("layer1_z", "texture", resource="view_z_low", visibility=S.FRAGMENT),
        Binding("peel", "uniform", "Peel", visibility=S.FRAGMENT),
    )
    reads = ("view_z_low",)
    writes = ("layer2_view_z_low",)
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

    def runs(self, frame):
        return frame.settings.layers == 2 and frame.mesh is not None

    def targets(self, t: Targets) -> tuple:
        return t.layer2.gbuffer_low, t.layer2.view_z_low, t.layer2.depth_low

    def bind_group(self, frame: Frame):
        sep = np.array([layer_separation(frame.settings), 0, 0, 0], np.float32)
        self.device.queue.write_buffer(self.peel_buffer, 0, sep)
        return self.bind(frame, cam=self.camera_buffer, peel=self.peel_buffer)
