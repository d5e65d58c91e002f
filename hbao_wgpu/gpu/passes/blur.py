"""The separable blur (wgsl/blur.wgsl)."""

from __future__ import annotations

from ...params import BLUR_BLOCK, blur_plan
from ..resources import Targets
from .base import Binding, Indirect, Pass, _groups


class BlurPass(Pass):
    """The blur's dispatches (Settings.blur, blur_passes: params.blur_plan), one axis
    each, ping-ponging between the two blur textures; an invocation blurs BLUR_BLOCK
    texels along its axis (wgsl/blur.wgsl).  `plan` makes the list.  With the frame's
    `tiles`, each dispatch runs over the blur list the HBAO pass's list step makes (which
    put AO 1 into both blur textures at the tiles left out)."""

    name = shader = "blur"
    plan = staticmethod(blur_plan)
    bindings = (
        Binding("K", "uniform", "Kernel"),
        Binding("src", "r32"),
        Binding("dst", "store", "r32float"),
        Binding("tiles", "read_storage", "TileList", "blur_tiles"),
    )
    reads = ("ao_low", "tile_lists")
    writes = ("ao_low",)

    def runs(self, frame):
        return frame.settings.blur_enabled

    def output(self, frame, name):
        return frame.targets.ao[self._last(frame.settings)]

    def _last(self, settings) -> int:
        """The AO buffer the last dispatch writes (t.ao[1], t.ao[2] in turn)."""
        n = len(self.plan(settings))
        return 0 if n == 0 else 1 + (n - 1) % 2

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        src, steps = 0, []
        for i, step in enumerate(self.plan(frame.settings)):
            dst = 1 + i % 2
            kernel = res.kernel_buffer(step.weights)
            group = self.bind(frame, f"blur {src}->{dst}", K=kernel, src=t.ao[src], dst=t.ao[dst])
            consts = {"AXIS": step.axis, "RADIUS": len(step.weights) - 1, "BILATERAL": int(step.bilateral)}
            if frame.tiles:
                consts["TILED"] = 1
            groups = Indirect(t.blur_tiles) if frame.tiles else self.groups(t, step.axis)
            steps.append((step.name, pipes.get(self, consts), group, groups))
            src = dst
        self._dispatch(enc, frame, ts, steps)

    def groups(self, t: Targets, axis: int) -> tuple[int, int, int]:
        """Workgroups covering the AO resolution, BLUR_BLOCK texels per invocation along `axis`."""
        w, h = t.low_width, t.low_height
        return _groups(-(-w // BLUR_BLOCK), h) if axis == 0 else _groups(w, -(-h // BLUR_BLOCK))
