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
    STORE_R32,
    STORE_RGBA32,
    UNFILTERABLE,
    Pass,
    S,
    SharedLayouts,
    _groups,
    _layout,
)


class LinearizeDepthPass(Pass):
    """Decode the depth of a G-buffer from elsewhere (Renderer.render_gbuffer_input) once
    into the view-z texture the later passes read (the G-buffer passes write their own).
    `layer` 2 decodes the given second-layer G-buffer into the layer-2 view z, with the
    layouts (and so the pipeline) of the layer-1 pass `first`."""

    name = shader = "linearize_depth"
    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts, layer: int = 1, first: LinearizeDepthPass | None = None):
        self.layer = layer
        if layer == 2:
            if first is None:
                raise ValueError("the layer-2 linearisation pass shares the layouts of a layer-1 pass: give `first`")
            self.name, self.device, self.layouts = "linearize_depth_2", device, first.layouts
        else:
            super().__init__(device, shared_layouts)

    def make_layouts(self, device, shared):
        own = _layout(
            device,
            "linearize_depth: gbuffer, view_z out",
            [(S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": STORE_R32})],
        )
        return [shared.params, own]

    def constants(self, settings):
        return {"DEPTH_ENCODING": DEPTH_CODE[settings.depth_encoding]}

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        src, dst = (t.gbuffer, t.view_z) if self.layer == 1 else (t.layer2.gbuffer, t.layer2.view_z)

        def make():
            return self.own_group(
                [{"binding": 0, "resource": t.view(src)}, {"binding": 1, "resource": t.view(dst)}], self.name
            )

        group = t.bind_groups.get(self.name, make)
        steps = [(self.name, self.pipeline(pipes, frame), group)]
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)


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

    def make_layouts(self, device, shared):
        tex, r32 = (S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, shared.r32)
        own = _layout(
            device, "normals: gbuffer, view_z, gbuffer out", [tex, r32, (S.COMPUTE, {"storage_texture": STORE_RGBA32})]
        )
        return [shared.params, own]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        out, out_view = self.scratch(t, "derived normals")

        def make():
            views = (t.view(t.gbuffer), t.view(t.view_z), out_view)
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        group = t.bind_groups.get((self.name, id(out)), make)
        steps = [(self.name, self.pipeline(pipes, frame), group)]
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)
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

    def make_layouts(self, device, shared):
        own = _layout(
            device,
            "downsample: view_z, view_z low out",
            [(S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": STORE_R32})],
        )
        return [shared.params, own]

    def constants(self, settings):
        return resolution_constants(settings)

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        pipe = pipes.get(self, self.constants(frame.settings))
        pairs = [(self.name, t.view_z, t.view_z_low)]
        if frame.settings.layers == 2 and frame.mesh is None:
            # a given layer 2 through the same texel of each block: an AO texel's two view z
            # are the two layers of one source pixel (tests/gpu/test_layers.py::
            # test_given_second_layer_goes_through_bit_for_bit); a mesh's is peeled at the
            # AO resolution at those pixels' centres (PeelPass), nothing to downsample
            pairs.append((f"{self.name}_2", t.layer2.view_z, t.layer2.view_z_low))
        steps = []
        for name, src, dst in pairs:

            def make(name=name, src=src, dst=dst):
                entries = [{"binding": 0, "resource": t.view(src)}, {"binding": 1, "resource": t.view(dst)}]
                return self.own_group(entries, name)

            steps.append((name, pipe, t.bind_groups.get(name, make)))
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group)


class DepthMipsPass(Pass):
    """Settings.depth_mips: the view-z MIP chain at the AO resolution (resources.DepthMips):
    level 0 copied from the AO resolution's view z, then one dispatch per coarser level l,
    each taking texel i * 2^l of that view z into its place in the chain's texture
    (wgsl/depth_mips.wgsl)."""

    name = shader = "depth_mips"

    def make_layouts(self, device, shared):
        tex_in, tex_out = (S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": STORE_R32})
        return [shared.params, _layout(device, "depth_mips: view z low, chain out", [tex_in, tex_out])]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        m = t.depth_mips
        src = {"texture": t.view_z_low}
        enc.copy_texture_to_texture(src, {"texture": m.texture}, (t.low_width, t.low_height, 1))

        def make():
            entries = [{"binding": 0, "resource": t.view(t.view_z_low)}, {"binding": 1, "resource": m.all}]
            return self.own_group(entries, self.name)

        group = t.bind_groups.get(self.name, make)
        steps = []
        for lvl in range(1, DEPTH_MIP_LEVELS + 1):
            size = (m.size[0] >> lvl, m.size[1] >> lvl)
            steps.append((f"{self.name}_{lvl}", pipes.get(self, {"MIP_LEVEL": lvl}), group, _groups(*size)))
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group)


class LayerPairPass(Pass):
    """Settings.layers = 2 (and 'auto', before its probe): both layers' view z at the AO
    resolution copied into one texture (resources.Layer2.pair: rg32float, or rgba32float
    where the device cannot store rg32float; wgsl/layer_pair.wgsl, layer_pair_rgba.wgsl),
    which the two-layer march reads with one load per sample."""

    name = "layer_pair"

    def make_layouts(self, device, shared):
        self.shader = "layer_pair" if shared.pair_format == "rg32float" else "layer_pair_rgba"
        store = {"access": "write-only", "format": shared.pair_format, "view_dimension": "2d"}
        entries = [(S.COMPUTE, shared.r32), (S.COMPUTE, {"storage_texture": store})]
        return [shared.compute, _layout(device, "layer_pair: layer-2 view z low, pair out", entries)]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets

        def make():
            views = (t.view(t.layer2.view_z_low), t.view(t.layer2.pair))
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        self._dispatch(enc, frame, ts, [(self.name, pipes.get(self, {}), t.bind_groups.get(self.name, make))])
