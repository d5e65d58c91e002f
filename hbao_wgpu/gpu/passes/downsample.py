"""View z at the AO resolution (wgsl/downsample.wgsl)."""

from __future__ import annotations

from ...params import resolution_constants
from .base import Binding, Pass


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
