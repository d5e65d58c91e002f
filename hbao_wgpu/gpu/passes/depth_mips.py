"""The view-z MIP chain, as an atlas (Settings.depth_mips; wgsl/depth_mips.wgsl)."""

from __future__ import annotations

from ...params import DEPTH_MIP_LEVELS
from .base import Binding, Pass, _groups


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
