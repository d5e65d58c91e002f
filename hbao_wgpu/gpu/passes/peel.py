"""The depth-peeled second layer (Settings.layers = 2; wgsl/gbuffer_peel.wgsl)."""

from __future__ import annotations

import numpy as np
import wgpu

from ...facing import vertex_orientation
from ...params import layer_separation
from ..resources import Targets
from .base import VERTEX_POSITIONS, Binding, Frame, GpuMesh, S, SharedLayouts
from .gbuffer import GBufferPass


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
