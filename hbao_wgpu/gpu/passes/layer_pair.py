"""Both layers' view z in one texel for the two-layer march (wgsl/layer_pair*.wgsl)."""

from __future__ import annotations

from .base import Binding, Pass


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
