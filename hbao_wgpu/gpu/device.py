"""Requesting the wgpu device: a Vulkan (or Metal/D3D12) adapter, timestamp
queries where the adapter has them, and the adapter's full texture and buffer limits."""

from __future__ import annotations

import wgpu

from .limits import default_limits

NO_ADAPTER = "install a Vulkan driver (Debian: apt-get install mesa-vulkan-drivers)"


def request_device(adapter=None, limits: str = "adapter", timestamps: bool = True) -> wgpu.GPUDevice:
    """A device on the preferred adapter.  Raises RuntimeError when there is none, or
    only wgpu's OpenGL fallback (its downlevel limits cannot render to rgba32float).

    limits: 'adapter' (the adapter's largest textures and buffers) or 'default' (exactly
    WebGPU's default limits, gpu/limits.py: what a device made elsewhere may hold).
    timestamps: ask for timestamp-query where the adapter has it (AOResult.times_ms)."""
    if limits not in ("adapter", "default"):
        raise ValueError(f"limits must be 'adapter' or 'default', not {limits!r}")
    adapter = adapter or wgpu.gpu.request_adapter_sync(power_preference="high-performance")
    if adapter is None:
        raise RuntimeError(f"no wgpu adapter found: {NO_ADAPTER}")
    if adapter.info.get("backend_type") == "OpenGL":
        raise RuntimeError(
            f"only an OpenGL adapter was found ({adapter.info.get('device')}); hbao-wgpu needs "
            f"Vulkan, Metal or D3D12: {NO_ADAPTER}"
        )
    features = [f for f in ("timestamp-query",) if timestamps and f in adapter.features]
    if limits == "default":
        required = default_limits(adapter)
    else:
        required = {name: adapter.limits[name] for name in ("max-texture-dimension-2d", "max-buffer-size")}
    return adapter.request_device_sync(required_features=features, required_limits=required, label="hbao-wgpu")
