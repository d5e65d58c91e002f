"""Depth linearisation of a G-buffer from elsewhere (wgsl/linearize_depth.wgsl)."""

from __future__ import annotations

from ...params import DEPTH_CODE
from .base import Binding, Pass, SharedLayouts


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
