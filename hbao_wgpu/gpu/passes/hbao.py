"""The march: the tile lists (TilesPass), the HBAO pass and the layers='auto' probe."""

from __future__ import annotations

import wgpu

from ...params import (
    BLUR_BLOCK,
    LAYER_PROBE_DELTA,
    LAYER_PROBE_STRIDE,
    WORKGROUP_SIZE,
    guard_texels,
    hbao_constants,
    probe_settings,
    projection_constants,
    resolution_constants,
)
from ...settings import Settings
from ..resources import NOISE_SIZE, Resources
from .base import (
    SHADER_FORMS,
    Binding,
    Frame,
    Indirect,
    Pass,
    Pipelines,
    SharedLayouts,
    _groups,
)
from .depth import _GBufferWriterPass  # noqa: F401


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


class HbaoPass(Pass):
    """March the horizons per pixel (HBAO or GTAO) into the raw AO texture: with the
    frame's `tiles` (Renderer.tiles) over the tiles HbaoTilesPass lists, else over the image."""

    name = shader = "hbao"
    projected = True
    bindings = (
        Binding("gbuf", "texture", resource="gbuffer"),
        Binding("noise_tex", "texture"),
        Binding("ao_out", "store", "r32float", "ao_raw"),
        Binding("zpair", "rg32"),
        Binding("zmips", "texture"),
        Binding("tiles", "read_storage", "TileList", "tiles"),
    )
    reads = ("normals", "view_z_low", "layer_pair", "depth_mips", "layer_count")
    writes = ("ao_low", "tile_lists")

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self.tiles = HbaoTilesPass(device, shared_layouts)
        self.form = "cpu"  # SHADER_FORMS: which march loop the pass compiles (Renderer(forms=...))

    def output(self, frame, name):
        return frame.targets.ao[0]

    def steps(self, enc, frame: Frame, pipes: Pipelines, res: Resources, group, out, pipe=None, make_list=True) -> list:
        """The pass's dispatch steps writing AO texture `out` through `group` (its group 1,
        or the gather ceiling's): with the frame's `tiles`, the tile list first (reset in
        `enc`; not with make_list=False, which leaves the list of the frame before) and
        then `pipe` (default: the pass's own, TILED) over the listed tiles."""
        if not frame.tiles:
            return [(self.name, pipe or self.pipeline(pipes, frame), group)]
        own = pipe or self.pipeline(pipes, frame, TILED=1)
        t = frame.targets
        march = (self.name, own, group, Indirect(t.tiles))
        if not make_list:
            return [march]
        lists = ((t.tiles, 1), (t.blur_tiles, BLUR_BLOCK))
        return [self.tiles.step(enc, frame, pipes, res, lists, ao_out=out), march]

    def constants(self, settings):
        return {**hbao_constants(settings, NOISE_SIZE), **SHADER_FORMS[self.form]}

    def group(self, frame: Frame, res: Resources, s: Settings, out: int):
        """Group 1 for settings `s`, writing AO buffer t.ao[out] (cached per frame size)."""
        t = frame.targets
        shift = guard_texels(frame.guard, s)  # the image's pixels keep their noise under a guard band
        noise = res.noise_view(s.noise, s.noise_seed, shift)
        # two layers: both view z in one texel (LayerPairPass); with one layer the shader
        # never reads zpair (LAYERS = 1 compiles the read out) and no layer-2 texture
        # exists: a 1x1 texture of the pair format stands in for it (the binding's format)
        z2 = t.view(t.layer2.pair) if s.layers == 2 else res.unread_pair_view()

        # without depth_mips zmips is never read (DEPTH_MIPS = 0) and no chain exists
        mips = t.depth_mips.all if s.depth_mips else t.view(t.view_z_low)

        return self.bind(frame, noise_tex=noise, ao_out=t.ao[out], zpair=z2, zmips=mips)

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        group = self.group(frame, res, frame.settings, 0)
        self._dispatch(enc, frame, ts, self.steps(enc, frame, pipes, res, group, t.ao[0]))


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

    bindings = (
        Binding("ao_one", "texture", resource="ao_a"),
        Binding("ao_two", "texture", resource="ao_b"),
        Binding("counts", "storage", "array<atomic<u32>, 2>"),
    )
    reads = ("normals", "view_z_low", "layer_pair", "depth_mips")
    writes = ("layer_count",)

    def runs(self, frame):
        return frame.probing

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

        count = pipes.get(self, {"DELTA": LAYER_PROBE_DELTA, "STRIDE": LAYER_PROBE_STRIDE})
        steps.append((self.name, count, self.bind(frame, counts=self.counts), groups))
        self._dispatch(enc, frame, ts, steps)
        frame.probe = res.staging(8)
        enc.copy_buffer_to_buffer(self.counts, 0, frame.probe, 0, 8)
