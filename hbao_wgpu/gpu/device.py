"""Requesting the wgpu device: a Vulkan (or Metal/D3D12) adapter, timestamp
queries where the adapter has them, and the adapter's full texture and buffer limits."""

from __future__ import annotations

import wgpu

NO_ADAPTER = "install a Vulkan driver (Debian: apt-get install mesa-vulkan-drivers)"


def request_device(adapter=None) -> wgpu.GPUDevice:
    """A device on the preferred adapter.  Raises RuntimeError when there is none, or
    only wgpu's OpenGL fallback (its downlevel limits cannot render to rgba32float)."""
    adapter = adapter or wgpu.gpu.request_adapter_sync(power_preference="high-performance")
    if adapter is None:
        raise RuntimeError(f"no wgpu adapter found: {NO_ADAPTER}")
    if adapter.info.get("backend_type") == "OpenGL":
        raise RuntimeError(
            f"only an OpenGL adapter was found ({adapter.info.get('device')}); hbao-wgpu needs "
            f"Vulkan, Metal or D3D12: {NO_ADAPTER}"
        )
    features = [f for f in ("timestamp-query",) if f in adapter.features]
    names = ("max-texture-dimension-2d", "max-buffer-size")
    limits = {name: adapter.limits[name] for name in names}
    return adapter.request_device_sync(required_features=features, required_limits=limits, label="hbao-wgpu")
