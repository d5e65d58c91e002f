"""GPU pass times in nanoseconds whatever a timestamp tick is: wgpu-native resolves raw
ticks, whose length is the queue's timestamp period (1 ns on lavapipe, tens of ns on
many AMD, Intel and Apple GPUs), so AOResult.times_ms scales by it."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb
from hbao_wgpu.gpu.renderer import pass_times_ms, timestamp_period

from helpers import demo


def test_ticks_are_scaled_by_the_period():
    """A 40 ns tick (a period many GPUs have) makes each tick 40 ns: reading ticks as
    nanoseconds would give 1/40 of each time."""
    ticks = np.array([1000, 1500, 1500, 4000], np.float64)
    assert pass_times_ms(ticks, ["a", "b"], 40.0) == pytest.approx({"a": 500 * 40 / 1e6, "b": 2500 * 40 / 1e6})
    assert pass_times_ms(ticks, ["a", "b"]) == pytest.approx({"a": 500 / 1e6, "b": 2500 / 1e6})


def test_all_zero_timestamps_give_no_times():
    """A driver that writes no timestamps resolves zeros: no times, rather than 0 ms each."""
    assert pass_times_ms(np.zeros(6), ["a", "b", "c"], 1.0) is None


@pytest.mark.parametrize("period", [0.0, -1.0, float("nan"), float("inf")])
def test_a_period_that_is_not_a_duration_is_refused(period):
    with pytest.raises(ValueError, match="positive number of nanoseconds"):
        pass_times_ms(np.ones(2), ["a"], period)


def test_the_renderer_reads_its_queues_period(renderer):
    assert renderer.timestamp_period_ns == (timestamp_period(renderer.device) if renderer.has_timestamps else 1.0)
    assert renderer.timestamp_period_ns > 0


@pytest.mark.timing
def test_summed_gpu_time_fits_in_the_wall_time(renderer):
    """The frame's GPU time (the passes run one after the other) cannot exceed the
    call's wall time, which includes it; a period taken 1000x too long breaks that, so
    the check would catch ticks read in the wrong unit."""
    if not renderer.has_timestamps:
        pytest.skip("adapter without timestamp queries")
    mesh, cam = demo(96)
    s = hb.Settings(radius=1.0)
    renderer.render(mesh, cam, s)  # pipelines built outside the measured call
    res = renderer.render(mesh, cam, s)
    gpu = sum(res.times_ms.values())
    # 1.02 and 0.2 ms: the wall clock and the GPU clock are read at different moments
    assert 0 < gpu <= 1.02 * res.wall_ms + 0.2, (gpu, res.wall_ms)
    true_period = renderer.timestamp_period_ns
    try:
        renderer.timestamp_period_ns = 1000.0 * true_period
        wrong = renderer.render(mesh, cam, s)
    finally:
        renderer.timestamp_period_ns = true_period
    assert sum(wrong.times_ms.values()) > 1.02 * wrong.wall_ms + 0.2
