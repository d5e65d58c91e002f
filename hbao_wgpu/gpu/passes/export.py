"""encode_ao's last pass: the AO into the caller's texture (wgsl/export_<format>.wgsl)."""

from __future__ import annotations

from .base import Binding, Pass, SharedLayouts


class ExportPass(Pass):
    """Renderer.encode_ao's last pass: the finished AO into the caller's texture of
    `format` (wgsl/export_<format>.wgsl; rgba formats get (ao, ao, ao, 1))."""

    name = "export"
    group0 = "params"
    FORMATS = ("r32float", "rgba16float", "rgba8unorm")  # wgsl/export_<format>.wgsl
    reads = ("ao",)
    writes = ("out",)

    @classmethod
    def shader_bindings(cls):
        return {f"export_{fmt}": (Binding("ao_in", "texture"), Binding("out_tex", "store", fmt)) for fmt in cls.FORMATS}

    def __init__(self, device, shared_layouts: SharedLayouts, format: str):
        self.format, self.shader = format, f"export_{format}"
        self.name = self.shader  # one pass per format in the frame graph
        super().__init__(device, shared_layouts)

    def runs(self, frame):
        return frame.external is not None and frame.external.format == self.format

    def encode(self, enc, frame, pipes, res, ts):
        group = self.bind(frame, self.shader, cache=False, ao_in=frame.source(self, "ao"), out_tex=frame.external.out)
        steps = [(self.shader, pipes.get(self, {}), group)]
        self._dispatch(enc, frame, ts, steps, groups=frame.full_groups)
