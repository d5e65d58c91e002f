"""Normals from view z for depth-only input (wgsl/normals.wgsl), and the scratch texture
the passes that write G-buffer normals share."""

from __future__ import annotations

import wgpu

from ..resources import LRU, Targets
from .base import Binding, Pass, SharedLayouts


class _GBufferWriterPass(Pass):
    """A pass that writes G-buffer normals into a scratch rgba32float texture of its own
    (one per image size, bounded), which is then copied over the G-buffer."""

    projected = True

    def __init__(self, device, shared_layouts: SharedLayouts):
        super().__init__(device, shared_layouts)
        self._textures = LRU(4)

    def scratch(self, t: Targets, label: str):
        return _gbuffer_scratch(self.device, self._textures, t, label)


class NormalsPass(_GBufferWriterPass):
    """Normals from the view z alone (wgsl/normals.wgsl), for a G-buffer given without
    normals: written into a texture of its own, then copied over the G-buffer, so the
    later passes read them as they read given ones."""

    name = shader = "normals"
    group0 = "params"
    bindings = (
        Binding("gbuf", "texture", resource="gbuffer"),  # the uploaded G-buffer: its depth (w)
        Binding("z_full", "r32", resource="view_z"),  # view z, 0 = background
        Binding("g_out", "store", "rgba32float"),
    )
    reads = ("view_z",)
    writes = ("normals",)

    def runs(self, frame):
        return frame.derive_normals

    def encode(self, enc, frame, pipes, res, ts):
        t = frame.targets
        out, out_view = self.scratch(t, "derived normals")

        steps = [(self.name, self.pipeline(pipes, frame), self.bind(frame, g_out=out_view))]
        self._dispatch(enc, frame, ts, steps, groups=frame.full_groups)
        enc.copy_texture_to_texture({"texture": out}, {"texture": t.gbuffer}, (t.width, t.height, 1))


def _gbuffer_scratch(device, cache: LRU, t: Targets, label: str):
    """(texture, view): an rgba32float storage texture of the G-buffer's size, kept in
    `cache`, for a pass that writes G-buffer texels and copies them over the G-buffer."""

    def make():
        usage = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
        tex = device.create_texture(size=(t.width, t.height, 1), format="rgba32float", usage=usage, label=label)
        return tex, tex.create_view(label=label)

    return cache.get((t.width, t.height), make)
