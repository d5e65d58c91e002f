"""encode_ao's own passes: the import of the caller's depth (and normals) and the export
into the caller's texture."""

from __future__ import annotations

from ...params import (
    projection_constants,
)
from .base import (
    STORE_R32,
    STORE_RGBA32,
    UNFILTERABLE,
    UNIFORM,
    Pass,
    S,
    SharedLayouts,
    _layout,
)
from .depth import _GBufferWriterPass


class ImportDepthPass(_GBufferWriterPass):
    """Renderer.encode_ao's first pass, in place of the depth linearisation: the view z
    and G-buffer normals from the caller's depth texture (and normals texture, if
    given), decoded as gpu/external.py's TextureInput says (wgsl/import_depth.wgsl)."""

    name = shader = "import_depth"

    def make_layouts(self, device, shared):
        tex = (S.COMPUTE, {"texture": UNFILTERABLE})
        own = _layout(
            device,
            "import_depth: depth, normals, decode, view_z out, gbuffer out",
            [
                tex,
                tex,
                (S.COMPUTE, {"buffer": UNIFORM}),
                (S.COMPUTE, {"storage_texture": STORE_R32}),
                (S.COMPUTE, {"storage_texture": STORE_RGBA32}),
            ],
        )
        return [shared.params, own]

    def encode(self, enc, frame, pipes, res, ts):
        t, x = frame.targets, frame.external
        g_out, g_view = self.scratch(t, "imported normals")
        # without HAS_NORMALS binding 1 is never read: any texture this pass does not write
        normals = x.normals if x.normals is not None else t.view(t.ao[0])
        consts = {"DEPTH_KIND": x.kind_code, **projection_constants(frame.proj)}
        layers = [(self.name, x.depth, normals, t.view_z, {"HAS_NORMALS": int(x.normals is not None)})]
        if x.depth2 is not None:  # LAYER2 reads layer 1's view z, written by the dispatch before
            layers.append((f"{self.name}_2", x.depth2, t.view(t.view_z), t.layer2.view_z, {"LAYER2": 1}))
        steps = []
        for name, depth, second, z_out, own in layers:
            views = (depth, second, {"buffer": x.decode}, t.view(z_out), g_view)
            # made per call, never cached: the caller's views may be new objects every frame (pygfx makes
            # them so), and a cache keyed on them would keep them alive or match a recycled id
            group = self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], name)
            steps.append((name, pipes.get(self, {**consts, **own}), group))
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)
        if x.normals is not None:  # without, the normals pass writes every G-buffer texel itself
            enc.copy_texture_to_texture({"texture": g_out}, {"texture": t.gbuffer}, (t.width, t.height, 1))


class ExportPass(Pass):
    """Renderer.encode_ao's last pass: the finished AO into the caller's texture of
    `format` (wgsl/export_<format>.wgsl; rgba formats get (ao, ao, ao, 1))."""

    name = "export"

    def __init__(self, device, shared_layouts: SharedLayouts, format: str):
        self.format, self.shader = format, f"export_{format}"
        super().__init__(device, shared_layouts)

    def make_layouts(self, device, shared):
        store = {"access": "write-only", "format": self.format, "view_dimension": "2d"}
        own = _layout(
            device,
            f"export: ao, {self.format} out",
            [(S.COMPUTE, {"texture": UNFILTERABLE}), (S.COMPUTE, {"storage_texture": store})],
        )
        return [shared.params, own]

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        entries = [{"binding": 0, "resource": t.view(frame.final)}, {"binding": 1, "resource": frame.external.out}]
        steps = [(self.shader, pipes.get(self, {}), self.own_group(entries, self.shader))]
        self._dispatch(enc, frame, ts, steps, group0=frame.params_group, groups=frame.full_groups)
