"""After the march: the separable blur and the upsample to full resolution."""

from __future__ import annotations

import numpy as np

from ...params import (
    BLUR_BLOCK,
    blur_plan,
    resolution_constants,
)
from ..resources import Targets
from .base import (
    READ_STORAGE,
    STORE_R32,
    UNIFORM,
    Indirect,
    Pass,
    S,
    SharedLayouts,
    _groups,
    _layout,
)
from .hbao import HbaoPass, TilesPass


class BlurPass(Pass):
    """The blur's dispatches (Settings.blur, blur_passes: params.blur_plan), one axis
    each, ping-ponging between the two blur textures; an invocation blurs BLUR_BLOCK
    texels along its axis (wgsl/blur.wgsl).  `plan` makes the list
    (benchmarks/blur_ab.py swaps it to time another plan in the same process)."""

    name = shader = "blur"
    plan = staticmethod(blur_plan)

    def __init__(self, device, shared_layouts: SharedLayouts, hbao: HbaoPass):
        super().__init__(device, shared_layouts)
        self.hbao = hbao

    @property
    def tiled(self) -> bool:
        """Over the blur list the HBAO pass's list step makes (wgsl/tiles.wgsl), so with
        the HBAO pass's own `tiled`."""
        return self.hbao.tiled

    def make_layouts(self, device, shared):
        own = _layout(
            device,
            "blur: kernel, src, dst, tiles",
            [
                (S.COMPUTE, {"buffer": UNIFORM}),
                (S.COMPUTE, shared.r32),
                (S.COMPUTE, {"storage_texture": STORE_R32}),
                (S.COMPUTE, {"buffer": READ_STORAGE}),
            ],
        )
        return [shared.compute, own]

    def encode(self, enc, frame, pipes, res, ts):
        """With `tiled`, each dispatch over the blur list (made with the HBAO pass's, which
        put AO 1 into both blur textures at the tiles left out)."""
        t = frame.targets
        src, steps = 0, []
        for i, step in enumerate(self.plan(frame.settings)):
            dst = 1 + i % 2
            kernel = res.kernel_buffer(step.weights)

            def make(kernel=kernel, src=src, dst=dst):
                return self.own_group(
                    [
                        {"binding": 0, "resource": {"buffer": kernel}},
                        {"binding": 1, "resource": t.view(t.ao[src])},
                        {"binding": 2, "resource": t.view(t.ao[dst])},
                        {"binding": 3, "resource": {"buffer": t.blur_tiles}},
                    ],
                    f"blur {src}->{dst}",
                )

            group = t.bind_groups.get((self.name, tuple(np.round(step.weights, 12)), src, dst), make)
            consts = {"AXIS": step.axis, "RADIUS": len(step.weights) - 1, "BILATERAL": int(step.bilateral)}
            if self.tiled:
                consts["TILED"] = 1
            groups = Indirect(t.blur_tiles) if self.tiled else self.groups(t, step.axis)
            steps.append((step.name, pipes.get(self, consts), group, groups))
            src = dst
        self._dispatch(enc, frame, ts, steps)
        frame.final = t.ao[src]

    def groups(self, t: Targets, axis: int) -> tuple[int, int, int]:
        """Workgroups covering the AO resolution, BLUR_BLOCK texels per invocation along `axis`."""
        w, h = t.low_width, t.low_height
        return _groups(-(-w // BLUR_BLOCK), h) if axis == 0 else _groups(w, -(-h // BLUR_BLOCK))


class UpsamplePass(Pass):
    """AO from the AO resolution to the full one, depth- and normal-aware, one invocation
    per block of full-resolution pixels (wgsl/upsample.wgsl): with `tiled` (the default;
    Renderer.tiles) over the tiles of blocks with a surface pixel (wgsl/tiles_upsample.wgsl)."""

    name = shader = "upsample"
    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self.tiles = TilesPass(
            device, shared_layouts, "upsample_tiles", "tiles_upsample", ("r32", "out"), reads_z=False
        )  # lists=1
        self.tiled = True

    def make_layouts(self, device, shared):
        r32 = (S.COMPUTE, shared.r32)
        own = _layout(
            device,
            "upsample: gbuffer, view_z, ao low, ao out, tiles",
            [
                (S.COMPUTE, shared.rgba32),
                r32,
                r32,
                (S.COMPUTE, {"storage_texture": STORE_R32}),
                (S.COMPUTE, {"buffer": READ_STORAGE}),
            ],
        )
        # group 0 without the AO-resolution view z (the shader reads it at full resolution, where
        # the downsample took it), so that the storage form fits WebGPU's default 4 storage textures
        return [shared.params, own]

    def constants(self, settings):
        return resolution_constants(settings)

    def encode(self, enc, frame, pipes, res, ts):
        t, src = frame.targets, frame.final

        def make():
            views = [t.view(v) for v in (t.gbuffer, t.view_z, src, t.ao_full)] + [{"buffer": t.upsample_tiles}]
            return self.own_group([{"binding": i, "resource": v} for i, v in enumerate(views)], self.name)

        group = t.bind_groups.get((self.name, id(src)), make)
        # one invocation per AO texel: its block of full-resolution pixels
        if self.tiled:
            listed = self.tiles.step(enc, frame, pipes, res, (t.view_z, t.ao_full), ((t.upsample_tiles, 1),))
            steps = [listed, (self.name, self.pipeline(pipes, frame, TILED=1), group, Indirect(t.upsample_tiles))]
        else:
            steps = [(self.name, self.pipeline(pipes, frame), group)]
        self._dispatch(enc, frame, ts, steps, group0=frame.low_params_group)
        frame.final = t.ao_full
