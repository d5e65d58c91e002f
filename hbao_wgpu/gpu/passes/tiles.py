"""The tile lists the HBAO pass, the blur and the upsample run over (wgsl/tiles.wgsl,
wgsl/tiles_upsample.wgsl)."""

from __future__ import annotations

from ...params import WORKGROUP_SIZE, resolution_constants
from ..resources import Resources
from .base import Binding, Frame, Pass, Pipelines, _groups


class TilesPass(Pass):
    """Tile lists (wgsl/tile_list.wgsl): the tiles of AO texels a pass runs over (those
    that need its work, by its own test), written with each list's indirect dispatch
    arguments to its buffer; the others get AO 1 in the pass's output(s).  Run as the
    first dispatch of a pass's compute pass (HbaoTilesPass: the HBAO pass's list and the
    blur's; UpsampleTilesPass: the upsample's; and the gather-ceiling benchmark)."""

    def constants(self, settings):
        return resolution_constants(settings)

    def step(self, enc, frame: Frame, pipes: Pipelines, res: Resources, lists: tuple, **given) -> tuple:
        """Reset each list buffer of `lists` ((buffer, tiles its pass runs per workgroup),
        ...; a copy into `enc`, so before the compute pass that runs the step) and return
        the dispatch step listing into them, its bindings as `given` (Pass.bind) or as
        declared: one invocation per tile (wgsl/tiles.wgsl)."""
        t = frame.targets
        across, down = -(-t.low_width // WORKGROUP_SIZE), -(-t.low_height // WORKGROUP_SIZE)  # tiles
        n = across * down
        for buf, per_group in lists:
            # rows enough that the columns stay within the workgroups a dimension allows
            units = -(-n // per_group)
            enc.copy_buffer_to_buffer(res.tile_header(max(1, -(-units // res.max_groups))), 0, buf, 0, 16)
        group = self.bind(frame, **given)
        return (self.name, pipes.get(self, self.constants(frame.settings)), group, _groups(across, down))


class HbaoTilesPass(TilesPass):
    """The HBAO pass's list and the blur's (wgsl/tiles.wgsl), AO 1 into the HBAO
    output and both blur textures at the tiles left out."""

    name, shader = "hbao_tiles", "tiles"
    bindings = (
        Binding("ao_out", "store", "r32float", "ao_raw"),
        Binding("blur_a", "store", "r32float", "ao_a"),
        Binding("blur_b", "store", "r32float", "ao_b"),
        Binding("tiles", "storage", "Tiles", "tiles"),  # the HBAO pass's: a tile per workgroup
        Binding("blur_tiles", "storage", "Tiles", "blur_tiles"),  # the blur's: BLUR_TILES_PER_GROUP
    )


class UpsampleTilesPass(TilesPass):
    """The upsample's list (wgsl/tiles_upsample.wgsl), AO 1 into the full-resolution AO
    at the tiles left out; group 0 the constants alone, as the upsample's."""

    name, shader = "upsample_tiles", "tiles_upsample"
    group0 = "low_params"
    bindings = (
        Binding("z_full", "r32", resource="view_z"),
        Binding("ao_out", "store", "r32float", "ao_full"),
        Binding("tiles", "storage", "Tiles", "upsample_tiles"),
    )
