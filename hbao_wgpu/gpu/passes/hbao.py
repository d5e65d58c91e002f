"""The HBAO pass: the march and its estimators (wgsl/hbao.wgsl)."""

from __future__ import annotations

from ...params import BLUR_BLOCK, guard_texels, hbao_constants
from ...settings import Settings
from ..resources import NOISE_SIZE, Resources
from .base import SHADER_FORMS, Binding, Frame, Indirect, Pass, Pipelines, SharedLayouts
from .tiles import HbaoTilesPass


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
