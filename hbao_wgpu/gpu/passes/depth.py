"""The passes between the G-buffer and the march: depth linearisation, normals from depth,
the downsample to the AO resolution, the view-z MIP chain and the layer pair."""

from __future__ import annotations

import wgpu

from ...params import (
    DEPTH_CODE,
    DEPTH_MIP_LEVELS,
    resolution_constants,
)
from ..resources import LRU, Targets
from .base import (
    Binding,
    Pass,
    SharedLayouts,
    _groups,
)


class LinearizeDepthPass(Pass):
    """Decode the depth of a G-buffer from elsewhere (Renderer.render_gbuffer_input) once
    into the view-z texture the later passes read (the G-buffer passes write their own).
    `layer` 2 decodes the given second-layer G-buffer into the layer-2 view z, with the
    layouts (and so the pipeline) of the layer-1 pass `first`."""

    name = shader = "linearize_depth"
    projected = True
    group0 = "params"
    bindings = (
        Binding("gbuf", "texture", resource="gbuffer"),
        Binding("z_out", "store", "r32float", "view_z"),
    )

    def __init__(self, device, shared_layouts: SharedLayouts, layer: int = 1, first: LinearizeDepthPass | None = None):
        self.layer = layer
        self.reads, self.writes = (("depth",), ("view_z",)) if layer == 1 else (("layer2_depth",), ("layer2_view_z",))
        if layer == 2:
            if first is None:
                raise ValueError("the layer-2 linearisation pass shares the layouts of a layer-1 pass: give `first`")
            self.name, self.device, self.layouts = "linearize_depth_2", device, first.layouts
        else:
            super().__init__(device, shared_layouts)

    def runs(self, frame):
        given = frame.mesh is None and frame.external is None  # a G-buffer from elsewhere
        return given and (self.layer == 1 or frame.settings.layers == 2)

    def constants(self, settings):
        return {"DEPTH_ENCODING": DEPTH_CODE[settings.depth_encoding]}

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        given = {} if self.layer == 1 else {"gbuf": t.layer2.gbuffer, "z_out": t.layer2.view_z}
        steps = [(self.name, self.pipeline(pipes, frame), self.bind(frame, self.name, **given))]
        self._dispatch(enc, frame, ts, steps, groups=frame.full_groups)


class _GBufferWriterPass(Pass):
    """A pass that writes G-buffer normals into a scratch rgba32float texture of its own
    (one per image size, bounded), which is then copied over the G-buffer."""

    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self._textures = LRU(4)

    def scratch(self, t: Targets, label: str):
        return _gbuffer_scratch(self.device, self._textures, t, label)


class NormalsPass(_GBufferWriterPass):
    """Normals from the view z alone (wgsl/normals.wgsl), for a G-buffer given without
    normals: written into a texture of its own, then copied over the G-buffer, so the
    later passes read them as they read given ones."""

    name = shader = "normals"
    group0 = "params"
    bindings = (
        Binding("gbuf", "texture", resource="gbuffer"),  # the uploaded G-buffer: its depth (w)
        Binding("z_full", "r32", resource="view_z"),  # view z, 0 = background
        Binding("g_out", "store", "rgba32float"),
    )
    reads = ("view_z",)
    writes = ("normals",)

    def runs(self, frame):
        return frame.derive_normals

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        out, out_view = self.scratch(t, "derived normals")

        steps = [(self.name, self.pipeline(pipes, frame), self.bind(frame, g_out=out_view))]
        self._dispatch(enc, frame, ts, steps, groups=frame.full_groups)
        enc.copy_texture_to_texture({"texture": out}, {"texture": t.gbuffer}, (t.width, t.height, 1))


def _gbuffer_scratch(device, cache: LRU, t: Targets, label: str):
    """(texture, view): an rgba32float storage texture of the G-buffer's size, kept in
    `cache`, for a pass that writes G-buffer texels and copies them over the G-buffer."""

    def make():
        usage = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
        tex = device.create_texture(size=(t.width, t.height, 1), format="rgba32float", usage=usage, label=label)
        return tex, tex.create_view(label=label)

    return cache.get((t.width, t.height), make)


class DownsamplePass(Pass):
    """View z at the AO resolution: one fixed source texel of each block (wgsl/downsample.wgsl),
    layer 1's and a given layer 2's."""

    name = shader = "downsample"
    group0 = "params"
    bindings = (
        Binding("z_full", "texture", resource="view_z"),
        Binding("z_low", "store", "r32float", "view_z_low"),
    )
    reads = ("view_z", "layer2_view_z")
    writes = ("view_z_low",)

    def runs(self, frame):
        return frame.targets.factor > 1

    def writes_for(self, frame):
        return self.writes + (("layer2_view_z_low",) if self._given_layer2(frame) else ())

    @staticmethod
    def _given_layer2(frame) -> bool:
        return frame.settings.layers == 2 and frame.mesh is None

    def constants(self, settings):
        return resolution_constants(settings)

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        pipe = pipes.get(self, self.constants(frame.settings))
        pairs = [(self.name, t.view_z, t.view_z_low)]
        if self._given_layer2(frame):
            # a given layer 2 through the same texel of each block: an AO texel's two view z
            # are the two layers of one source pixel (tests/gpu/test_layers.py::
            # test_given_second_layer_goes_through_bit_for_bit); a mesh's is peeled at the
            # AO resolution at those pixels' centres (PeelPass), nothing to downsample
            pairs.append((f"{self.name}_2", t.layer2.view_z, t.layer2.view_z_low))
        steps = [(name, pipe, self.bind(frame, name, z_full=src, z_low=dst)) for name, src, dst in pairs]
        self._dispatch(enc, frame, ts, steps)


class DepthMipsPass(Pass):
    """Settings.depth_mips: the view-z MIP chain at the AO resolution (resources.DepthMips):
    level 0 copied from the AO resolution's view z, then one dispatch per coarser level l,
    each taking texel i * 2^l of that view z into its place in the chain's texture
    (wgsl/depth_mips.wgsl)."""

    name = shader = "depth_mips"
    group0 = "params"
    bindings = (
        Binding("z_low", "texture", resource="view_z_low"),  # the AO resolution's view z
        Binding("atlas", "store", "r32float", "depth_mips"),  # the chain: level l written
    )
    reads = ("view_z_low",)
    writes = ("depth_mips",)

    def runs(self, frame):
        return bool(frame.settings.depth_mips)

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        m = t.depth_mips
        src = {"texture": t.view_z_low}
        enc.copy_texture_to_texture(src, {"texture": m.texture}, (t.low_width, t.low_height, 1))

        group = self.bind(frame)
        steps = []
        for lvl in range(1, DEPTH_MIP_LEVELS + 1):
            size = (m.size[0] >> lvl, m.size[1] >> lvl)
            steps.append((f"{self.name}_{lvl}", pipes.get(self, {"MIP_LEVEL": lvl}), group, _groups(*size)))
        self._dispatch(enc, frame, ts, steps)


class LayerPairPass(Pass):
    """Settings.layers = 2 (and 'auto', before its probe): both layers' view z at the AO
    resolution copied into one texture (resources.Layer2.pair: rg32float, or rgba32float
    where the device cannot store rg32float; wgsl/layer_pair.wgsl, layer_pair_rgba.wgsl),
    which the two-layer march reads with one load per sample."""

    name = "layer_pair"
    reads = ("view_z_low", "layer2_view_z_low")
    writes = ("layer_pair",)

    @classmethod
    def shader_bindings(cls):
        def bindings(fmt):
            return (
                Binding("z2_low", "r32", resource="layer2_view_z_low"),  # layer 2's view z, AO resolution
                Binding("pair_out", "store", fmt, "layer2_pair"),
            )

        return {"layer_pair": bindings("rg32float"), "layer_pair_rgba": bindings("rgba32float")}

    def make_layouts(self, device, shared):
        self.shader = "layer_pair" if shared.pair_format == "rg32float" else "layer_pair_rgba"
        return super().make_layouts(device, shared)

    def runs(self, frame):
        return frame.settings.layers == 2

    def encode(self, enc, frame, pipes, res, ts):
        self._dispatch(enc, frame, ts, [(self.name, pipes.get(self, {}), self.bind(frame))])
