"""The G-buffer render pass: layer 1's face normals, encoded depth and view z (wgsl/gbuffer.wgsl)."""

from __future__ import annotations

import wgpu

from ...params import DEPTH_CODE
from ..raster_camera import aabb_in_frustum, camera_block
from ..resources import Targets
from .base import VERTEX_POSITIONS, Binding, Frame, GpuMesh, Pass, S, SharedLayouts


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
