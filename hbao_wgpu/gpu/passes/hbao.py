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
    READ_STORAGE,
    SHADER_FORMS,
    STORAGE,
    STORE_R32,
    UNFILTERABLE,
    Frame,
    Indirect,
    Pass,
    Pipelines,
    S,
    SharedLayouts,
    _groups,
    _layout,
)
from .depth import _GBufferWriterPass  # noqa: F401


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
