"""encode_ao's first pass: the caller's depth (and normals) imported (wgsl/import_depth.wgsl)."""

from __future__ import annotations

from ...params import projection_constants
from .base import Binding
from .normals import _GBufferWriterPass


class ImportDepthPass(_GBufferWriterPass):
    """Renderer.encode_ao's first pass, in place of the depth linearisation: the view z
    and G-buffer normals from the caller's depth texture (and normals texture, if
    given), decoded as gpu/external.py's TextureInput says (wgsl/import_depth.wgsl)."""

    name = shader = "import_depth"
    group0 = "params"
    bindings = (
        Binding("depth_in", "texture"),
        Binding("normals_in", "texture"),
        Binding("D", "uniform", "Decode"),
        Binding("z_out", "store", "r32float"),
        Binding("g_out", "store", "rgba32float"),
    )
    writes = ("view_z",)

    def runs(self, frame):
        return frame.external is not None

    def writes_for(self, frame):
        x = frame.external
        given = (("normals", x.normals), ("layer2_view_z", x.depth2))
        return self.writes + tuple(name for name, view in given if view is not None)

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
            # made per call, never cached: the caller's views may be new objects every frame (pygfx makes
            # them so), and a cache keyed on them would keep them alive
            resources = {"depth_in": depth, "normals_in": second, "D": x.decode, "z_out": z_out, "g_out": g_view}
            group = self.bind(frame, name, cache=False, **resources)
            steps.append((name, pipes.get(self, {**consts, **own}), group))
        self._dispatch(enc, frame, ts, steps, groups=frame.full_groups)
        if x.normals is not None:  # without, the normals pass writes every G-buffer texel itself
            enc.copy_texture_to_texture({"texture": g_out}, {"texture": t.gbuffer}, (t.width, t.height, 1))
