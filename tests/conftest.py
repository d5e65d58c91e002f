"""Shared fixtures: one Renderer for the session, seeded NumPy, failure images."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from helpers import ON_CI
from helpers import compare as _compare

ARTIFACTS = Path(os.environ.get("HBAO_TEST_ARTIFACTS", Path(__file__).resolve().parent.parent / "test-artifacts"))
os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")


@pytest.fixture(autouse=True)
def _numpy_strict():
    np.random.seed(0)
    # A silent NaN, Inf or division by zero in a twin is a bug; underflow to a
    # subnormal or zero (tiny matrix entries, subnormal angles) is not.
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)


_renderer = None


# HBAO_TEST_LIMITS=default runs the session's renderer on a device holding exactly WebGPU's
# default limits; HBAO_TEST_READS picks its read kind (.ci/run runs the GPU tests so too).
TEST_LIMITS = os.environ.get("HBAO_TEST_LIMITS", "adapter")
TEST_READS = os.environ.get("HBAO_TEST_READS", "auto")


@pytest.fixture(scope="session")
def renderer():
    """The session's Renderer.  No adapter: skip locally, fail on CI."""
    global _renderer
    if _renderer is None:
        try:
            from hbao_wgpu.gpu import Renderer
            from hbao_wgpu.gpu.device import request_device

            _renderer = Renderer(request_device(limits=TEST_LIMITS), reads=TEST_READS)
        except Exception as e:  # no driver, no adapter
            if ON_CI:
                pytest.fail(f"CI must run on a wgpu adapter (lavapipe), but none was found: {e}", pytrace=False)
            pytest.skip(f"no wgpu adapter: {e}")
    return _renderer


@pytest.fixture
def save_failure_images(request):
    """Call with name -> (H, W) arrays; writes PNGs to test-artifacts/<test>/ (CI prints the folder)."""

    def save(**images):
        import imageio.v3 as iio

        out = ARTIFACTS / request.node.name.replace("/", "_")
        out.mkdir(parents=True, exist_ok=True)
        for name, img in images.items():
            a = np.nan_to_num(np.asarray(img, np.float64))
            if name.startswith("diff"):
                a = a / max(np.abs(a).max(), 1e-12)
            iio.imwrite(out / f"{name}.png", np.round(np.clip(np.abs(a), 0, 1) * 255).astype(np.uint8))
        return out

    return save


@pytest.fixture
def compare(save_failure_images):
    """compare(gpu, cpu, max_tol, mean_tol, what): assert |gpu - cpu| is within max_tol
    (every pixel) and mean_tol (mean); writes gpu/twin/diff images on failure."""
    return lambda gpu, cpu, max_tol, mean_tol, what="": _compare(gpu, cpu, max_tol, mean_tol, save_failure_images, what)


@pytest.fixture(scope="session")
def adapter(renderer):
    """For a test that makes its own device or renderer (the CLI, hb.render, a process of
    its own): there is an adapter (as the renderer fixture: skip locally, fail on CI)."""
    return renderer.device.adapter


# the fixtures whose tests need a wgpu adapter: they are marked `gpu`
DEVICE_FIXTURES = ("renderer", "adapter")


def pytest_collection_modifyitems(config, items):
    """Mark `gpu` every test that needs a wgpu adapter: those that use a device fixture
    (DEVICE_FIXTURES, directly or through another fixture), and `benchmarks` the tests
    of the benchmark tools (their files are named so); `slow` and `timing` stay explicit.  So
    `pytest -m "not gpu"` runs the device-free tests without a driver
    (WGPUPY_WGPU_ADAPTER_NAME=none hides the adapter to check that)."""
    for item in items:
        if set(DEVICE_FIXTURES) & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.gpu)
        if "benchmark" in item.path.name:  # the benchmark tools' smoke tests
            item.add_marker(pytest.mark.benchmarks)
