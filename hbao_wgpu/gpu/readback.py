"""What a render gives back (AOResult) and how it gets there: the read-back copies in
row tiles, the pending render that maps them, and the pass timestamps."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import wgpu

from ..params import crop_guard, guard_texels
from .passes import Frame
from .resources import Resources


@dataclass
class AOResult:
    """What a render gives back.

    ao: (H, W) float32 in [0, 1], 1 = unoccluded (after the blur).
    raw_ao: (H, W) float32, the HBAO pass output before the blur (if requested).
    gbuffer: (H, W, 4) float32, view normal xyz + encoded depth (if requested).
    gbuffer2: the same of the second depth layer (Settings.layers = 2, if requested): the
      peel's at the AO resolution (ceil(size / f), like raw_ao; texel i holds the surface
      at the centre of full-resolution pixel f*i, the pixel layer 1's AO texel i is taken
      from), a layer 2 given to ao_from_gbuffer at full resolution.
    times_ms: GPU time in ms of each pass that ran, by pass name ('gbuffer',
      'hbao', 'blur'; 'linearize_depth' for a G-buffer from elsewhere; timestamp
      queries: from the end of the pass before to the pass's own end, so they add up
      to the frame's GPU time; on lavapipe a pass's work can be counted in its
      neighbour's time), or None when the adapter has no timestamps.
    wall_ms: wall time of the whole call, ms.
    passes: the dispatches, in order (the G-buffer pass, then one name per compute
      dispatch, e.g. 'blur_x').
    draws: draw_indexed calls of the G-buffer pass (mesh parts left after frustum culling).
    radius: the AO radius used, view-space units (a 'scene' radius resolved).
    guard_px: the guard band's margin (Settings.guard_band), full-resolution pixels per
      side; ao, raw_ao, gbuffer and gbuffer2 are cropped to the image all the same.
    padded: with a guard band and intermediates, the uncropped raw_ao, gbuffer (and
      gbuffer2; it and raw_ao at the AO resolution): what the passes saw, for the twin
      (validation/twin/frame.py run_guarded).
    layers: the depth layers the HBAO pass marched (Settings.layers = 'auto' resolved).
    resolution: the AO resolution that ran (Settings.resolution = 'auto' resolved).
    layer_share: with 'auto', the share of surface AO texels the probe found layer 2
      darkens (the choice is 2 where it reaches params.LAYER_PROBE_SHARE); else None.
    """

    ao: np.ndarray
    raw_ao: np.ndarray | None = None
    gbuffer: np.ndarray | None = None
    times_ms: dict | None = None
    wall_ms: float = 0.0
    passes: list = field(default_factory=list)
    draws: int = 0
    radius: float = 0.0
    gbuffer2: np.ndarray | None = None
    guard_px: int = 0
    padded: dict | None = None
    layers: int = 1
    layer_share: float | None = None
    resolution: str = "full"


@dataclass
class _Read:
    """One texture copied out in row tiles: [(staging buffer, first row, rows)]."""

    tiles: list
    width: int
    height: int
    bytes_per_row: int
    texel_bytes: int
    channels: int


def _map(buf, nbytes: int) -> np.ndarray:
    buf.map_sync(wgpu.MapMode.READ)
    try:
        return np.frombuffer(buf.read_mapped(0, nbytes, copy=True), np.uint8)
    finally:
        buf.unmap()


def _read_array(r: _Read) -> np.ndarray:
    out = np.empty((r.height, r.width * r.texel_bytes), np.uint8)
    for buf, y0, rows in r.tiles:
        out[y0 : y0 + rows] = _map(buf, r.bytes_per_row * rows).reshape(rows, r.bytes_per_row)[:, : out.shape[1]]
    a = out.view(np.float32)
    return a.reshape(r.height, r.width) if r.channels == 1 else a.reshape(r.height, r.width, r.channels)


def readback(enc, res: Resources, tex, texel_bytes: int, channels: int, max_bytes: int, inset: int = 0) -> _Read:
    """Copy a texture into staging buffers, in row tiles of at most max_bytes (rows
    padded to 256 bytes); `inset` texels on every side are left out (a guard band)."""
    w, h = tex.size[0] - 2 * inset, tex.size[1] - 2 * inset
    bpr = -(-w * texel_bytes // 256) * 256
    rows_per_tile = max(1, min(h, max_bytes // bpr))
    tiles = []
    for y0 in range(0, h, rows_per_tile):
        rows = min(rows_per_tile, h - y0)
        buf = res.staging(bpr * rows)
        enc.copy_texture_to_buffer(
            {"texture": tex, "origin": (inset, inset + y0, 0)},
            {"buffer": buf, "offset": 0, "bytes_per_row": bpr, "rows_per_image": rows},
            (w, rows, 1),
        )
        tiles.append((buf, y0, rows))
    return _Read(tiles, w, h, bpr, texel_bytes, channels)


class PendingRender:
    """A render queued on the GPU (Renderer.submit); `result()` reads it back once
    (later calls return the same AOResult)."""

    # renderer: the Renderer that submitted it (not imported here: renderer.py imports this module)
    def __init__(self, renderer: Any, frame: Frame, reads: dict, query, timed: list, t0: float):
        self._r, self._frame, self._reads, self._query, self._timed, self._t0 = renderer, frame, reads, query, timed, t0
        self._result: AOResult | None = None

    def result(self) -> AOResult:
        with self._r._lock:
            if self._result is None:
                try:
                    self._result = self._read_all()
                finally:  # the staging buffers go back to the pool whatever happened
                    for r in self._reads.values():
                        for buf, _, _ in r.tiles:
                            self._r.resources.release(buf)
                    if self._query is not None:
                        self._r.resources.release(self._query)
                    self._reads, self._query = {}, None
        return self._result

    def _read_all(self) -> AOResult:
        arrays = {name: _read_array(r) for name, r in self._reads.items()}
        f = self._frame
        res = AOResult(arrays["ao"], arrays.get("raw_ao"), arrays.get("gbuffer"), passes=f.dispatches, draws=f.draws)
        res.radius, res.gbuffer2, res.guard_px = f.settings.radius, arrays.get("gbuffer2"), f.guard
        if f.guard and "gbuffer" in arrays:  # intermediates are read whole and cropped here
            res.padded = {k: arrays[k] for k in ("raw_ao", "gbuffer", "gbuffer2") if k in arrays}
            k = guard_texels(f.guard, f.settings)
            res.raw_ao, res.gbuffer = crop_guard(res.padded["raw_ao"], k), crop_guard(res.padded["gbuffer"], f.guard)
            if res.gbuffer2 is not None:  # the peel's (a guard band needs the mesh): at the AO resolution
                res.gbuffer2 = crop_guard(res.gbuffer2, k)
        res.layers, res.layer_share = int(f.settings.layers), f.layer_share  # resolved: 1 or 2
        res.resolution = f.settings.resolution
        if self._query is not None:
            q = _map(self._query, 16 * len(self._timed)).view(np.uint64).astype(np.float64)
            res.times_ms = pass_times_ms(q, self._timed, self._r.timestamp_period_ns)
        res.wall_ms = (time.perf_counter() - self._t0) * 1e3
        return res


def pass_times_ms(q: np.ndarray, names: list, period_ns: float = 1.0) -> dict | None:
    """Each pass's time (ms) from its timestamp pair (queries 2i, 2i + 1, in ticks of
    `period_ns` nanoseconds: wgpu-native resolves raw ticks, whose length is the queue's
    timestamp period, timestamp_period()): from the end of the pass before it (for the
    first pass: its own beginning) to its own end.  None when every timestamp is 0 (a
    driver that did not write them), so that no pass reads 0 ms.  A pass's
    beginning-of-pass timestamp cannot be trusted on lavapipe: it is recorded lazily and
    can land after the pass's work, whereas the end-of-pass timestamps flush and keep
    the order.  The passes of one frame run one after the other (each reads what the
    one before wrote), so end-to-end differences are the time each pass added
    (tests/gpu/test_layers.py::test_pass_times_add_up_with_two_layers)."""
    if not np.isfinite(period_ns) or period_ns <= 0:
        raise ValueError(f"a timestamp period must be a positive number of nanoseconds, not {period_ns!r}")
    q = np.asarray(q, np.float64)[: 2 * len(names)]
    if not q.any():
        return None
    ends = q[1::2][: len(names)]
    starts = np.concatenate([q[:1], ends[:-1]])
    return {name: float(max(e - b, 0.0)) * period_ns / 1e6 for name, b, e in zip(names, starts, ends, strict=True)}


def timestamp_period(device) -> float:
    """Nanoseconds per timestamp tick on `device`'s queue (1.0 on lavapipe; tens of ns
    on many AMD, Intel and Apple GPUs).  WebGPU resolves timestamps in ns, but
    wgpu-native resolves raw ticks unless its instance normalises them (an instance
    flag, which a device made by someone else may not have set), so the period is
    asked of the queue; 1.0 where the backend has no such call (a normalising one)."""
    try:
        from wgpu.backends.wgpu_native._ffi import lib
    except ImportError:  # another wgpu backend: timestamps are WebGPU's nanoseconds
        return 1.0
    internal = getattr(device.queue, "_internal", None)
    if internal is None:
        return 1.0
    period = float(lib.wgpuQueueGetTimestampPeriod(internal))
    return period if np.isfinite(period) and period > 0 else 1.0


class Timestamps:
    """One timestamp pair per encoded pass (slot i: queries 2i, 2i + 1; `passes` slots,
    the most passes one call can run), resolved into a staging buffer that the
    PendingRender reads back."""

    def __init__(self, device, resources: Resources, passes: int):
        self.resources = resources
        self.query_set = device.create_query_set(type="timestamp", count=2 * passes, label="pass times")
        self.buffer = device.create_buffer(
            size=16 * passes, usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC, label="times"
        )

    def writes(self, i: int) -> dict:
        return {
            "query_set": self.query_set,
            "beginning_of_pass_write_index": 2 * i,
            "end_of_pass_write_index": 2 * i + 1,
        }

    def resolve(self, enc, n_passes: int):
        n = 2 * n_passes
        enc.resolve_query_set(self.query_set, 0, n, self.buffer, 0)
        staging = self.resources.staging(8 * n)
        enc.copy_buffer_to_buffer(self.buffer, 0, staging, 0, 8 * n)
        return staging
