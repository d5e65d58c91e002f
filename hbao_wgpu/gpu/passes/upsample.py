"""The depth- and normal-aware upsample to full resolution (wgsl/upsample.wgsl)."""

from __future__ import annotations

from ...params import resolution_constants
from .base import Binding, Indirect, Pass, SharedLayouts
from .tiles import UpsampleTilesPass


class UpsamplePass(Pass):
    """AO from the AO resolution to the full one, depth- and normal-aware, one invocation
    per block of full-resolution pixels (wgsl/upsample.wgsl): with the frame's `tiles`
    (Renderer.tiles) over the tiles of blocks with a surface pixel (wgsl/tiles_upsample.wgsl).
    Its group 0 is the constants alone (it reads view z at full resolution, where the
    downsample took it), so that its storage form fits WebGPU's default 4 storage textures."""

    name = shader = "upsample"
    projected = True
    group0 = "low_params"
    bindings = (
        Binding("gbuf", "rgba32", resource="gbuffer"),  # full resolution: normals
        Binding("z_full", "r32", resource="view_z"),  # full resolution: view z
        Binding("ao_low", "r32"),  # AO at the AO resolution
        Binding("ao_out", "store", "r32float", "ao_full"),
        Binding("tiles", "read_storage", "TileList", "upsample_tiles"),
    )
    reads = ("ao_low", "normals", "view_z")
    writes = ("ao",)

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self.tiles = UpsampleTilesPass(device, shared_layouts)

    def runs(self, frame):
        return frame.targets.factor > 1

    def output(self, frame, name):
        return frame.targets.ao_full

    def constants(self, settings):
        return resolution_constants(settings)

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        group = self.bind(frame, ao_low=frame.source(self, "ao_low"))
        # one invocation per AO texel: its block of full-resolution pixels
        if frame.tiles:
            listed = self.tiles.step(enc, frame, pipes, res, ((t.upsample_tiles, 1),))
            steps = [listed, (self.name, self.pipeline(pipes, frame, TILED=1), group, Indirect(t.upsample_tiles))]
        else:
            steps = [(self.name, self.pipeline(pipes, frame), group)]
        self._dispatch(enc, frame, ts, steps)
