"""Every cache the Renderer keeps is bounded (least recently used entries go), and
read-back works in row tiles where one buffer could not hold an image; sizes the
device cannot hold are refused before GPU work."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.gpu.passes import Pipelines
from hbao_wgpu.gpu.resources import Resources

from helpers import demo


@pytest.fixture
def fresh(renderer):
    """A Renderer of its own on the session's device, so the counts start at zero."""
    return Renderer(renderer.device)


def test_pipeline_cache_is_bounded(fresh):
    """Each new step count is a pipeline of its own; past the bound the least recently
    used ones go (the bound is lowered to 8 here so the test compiles few shaders; the
    default is Pipelines.MAX = 64)."""
    mesh, cam = demo(8)
    gm = fresh.upload(mesh)
    fresh.pipelines._cache.size = fresh.pipelines.compiled.size = 8
    for steps in range(1, 13):
        fresh.render(gm, cam, hb.Settings(steps=steps, directions=4, blur="none"))
    # + the G-buffer pipeline (it writes view z: no linearisation) and the HBAO pass's tile list
    assert fresh.pipeline_builds == 12 + 2
    assert len(fresh.pipelines._cache) == 8 and len(fresh.compiled) == 8
    assert Pipelines.MAX == 64


def test_textures_noise_kernels_and_staging_are_bounded(fresh):
    mesh, cam = demo(8)
    gm = fresh.upload(mesh)
    res = fresh.resources
    for i in range(Resources.MAX_SIZES + 3):
        fresh.render(gm, cam.with_size(8 + i, 8), intermediates=True)
    assert len(res.targets) == Resources.MAX_SIZES
    assert res.staging_count <= Resources.MAX_STAGING
    for seed in range(Resources.MAX_NOISE + 3):
        fresh.render(gm, cam, hb.Settings(noise="white", noise_seed=seed, blur="none"))
    assert len(res.noise) == Resources.MAX_NOISE
    for k in range(1, Resources.MAX_KERNELS + 4):
        fresh.render(gm, cam, hb.Settings(blur="gaussian_wide", blur_passes=k))
    assert len(res.kernels) == Resources.MAX_KERNELS
    assert all(len(t.bind_groups) <= t.bind_groups.size for _, t in res.targets.items())


def test_staging_buffers_are_reused_for_a_size_seen_before(fresh):
    mesh, cam = demo(16)
    gm = fresh.upload(mesh)
    fresh.render(gm, cam, intermediates=True)
    made = fresh.resources.staging_created
    for _ in range(5):
        fresh.render(gm, cam, intermediates=True)
    assert fresh.resources.staging_created == made


@pytest.mark.parametrize("tile_bytes", [1, 700, 5000])
def test_read_back_in_row_tiles_equals_one_buffer(fresh, tile_bytes):
    """An image whose read-back does not fit one buffer (the G-buffer of a 16384^2 image
    is 4 GiB, beyond max-buffer-size) is copied out in row bands: the same arrays."""
    mesh, cam = demo(37, 29)
    ref = fresh.render(mesh, cam, intermediates=True)
    fresh.max_readback_bytes = tile_bytes  # 1 byte: one row a tile
    got = fresh.render(mesh, cam, intermediates=True)
    for name in ("ao", "raw_ao", "gbuffer"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)


def test_a_mesh_beyond_the_buffer_limit_is_refused_before_gpu_work(fresh, monkeypatch):
    fresh.max_buffer = 1000  # pretend a device with 1000-byte buffers
    monkeypatch.setattr(fresh, "_run", lambda *a, **k: pytest.fail("GPU work before the check"))
    with pytest.raises(ValueError, match="max-buffer-size"):
        fresh.render(trimesh.creation.icosphere(subdivisions=3), hb.Camera(width=8, height=8))
