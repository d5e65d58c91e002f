"""The layers='auto' probe (wgsl/layer_probe.wgsl)."""

from __future__ import annotations

import wgpu

from ...params import LAYER_PROBE_DELTA, LAYER_PROBE_STRIDE, probe_overrides, probe_settings, projection_constants
from .base import Binding, Pass, SharedLayouts, _groups
from .hbao import HbaoPass


class LayerProbePass(Pass):
    """Settings.layers = 'auto': the probe march (params.probe_settings) with one and with
    two layers into the blur buffers t.ao[1], t.ao[2] (free until the blur), then a count
    of the surface texels and of those layer 2 darkens (wgsl/layer_probe.wgsl) copied
    into `frame.probe`, a staging buffer the renderer reads before the HBAO pass."""

    name = shader = "layer_probe"

    def __init__(self, device, shared_layouts: SharedLayouts, hbao: HbaoPass):
        super().__init__(device, shared_layouts)
        self.hbao = hbao
        usage = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC | wgpu.BufferUsage.COPY_DST
        self.counts = device.create_buffer(size=8, usage=usage, label="layer probe counts")

    bindings = (
        Binding("ao_one", "texture", resource="ao_a"),
        Binding("ao_two", "texture", resource="ao_b"),
        Binding("counts", "storage", "array<atomic<u32>, 2>"),
    )
    reads = ("normals", "view_z_low", "layer_pair", "depth_mips")
    writes = ("layer_count",)

    def runs(self, frame):
        return frame.probing

    def encode(self, enc, frame, pipes, res, ts):
        t, probe = frame.targets, probe_settings(frame.settings)
        # every LAYER_PROBE_STRIDE-th AO texel per axis, written compactly
        groups = _groups(-(-t.low_width // LAYER_PROBE_STRIDE), -(-t.low_height // LAYER_PROBE_STRIDE))
        enc.clear_buffer(self.counts)
        steps = []
        for layers in (1, 2):
            # both runs march sectors (hbao.wgsl, LAYERS = 2), the first as if layer 2
            # were empty (LAYER2_EMPTY): the difference is what layer 2 adds, not what
            # the sector march differs from the horizon by
            group = self.hbao.group(frame, res, probe, layers)
            empty = {"LAYER2_EMPTY": 1} if layers == 1 else {}
            constants = {
                **self.hbao.constants(probe),
                **probe_overrides(frame.settings),
                **projection_constants(frame.proj),
                **empty,
            }
            pipe = pipes.get(self.hbao, {**constants, "STRIDE": LAYER_PROBE_STRIDE})
            steps.append((f"{self.name}_hbao_{layers}", pipe, group, groups))

        count = pipes.get(self, {"DELTA": LAYER_PROBE_DELTA, "STRIDE": LAYER_PROBE_STRIDE})
        steps.append((self.name, count, self.bind(frame, counts=self.counts), groups))
        self._dispatch(enc, frame, ts, steps)
        frame.probe = res.staging(8)
        enc.copy_buffer_to_buffer(self.counts, 0, frame.probe, 0, 8)
