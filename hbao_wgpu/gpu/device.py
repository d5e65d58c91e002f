"""Requesting the wgpu device: the preferred adapter, timestamp queries where the
adapter has them, and the adapter's full texture and buffer limits (or WebGPU's
defaults); and what a device must offer for the G-buffer pass."""

from __future__ import annotations

import wgpu

from .limits import default_limits

NO_ADAPTER = "install a Vulkan driver (Debian: apt-get install mesa-vulkan-drivers)"


FLOAT_TARGETS = ("rgba32float", "r32float")  # the G-buffer pass's colour targets


def check_float_targets(device) -> None:
    """RuntimeError naming what is missing where `device` cannot render to the G-buffer
    pass's float colour targets (an OpenGL driver without float colour buffers)."""
    for fmt in FLOAT_TARGETS:
        try:
            device.create_texture(
                size=(1, 1, 1), format=fmt, usage=wgpu.TextureUsage.RENDER_ATTACHMENT, label=f"{fmt} target probe"
            )
        except wgpu.GPUValidationError:
            info = device.adapter.info
            raise RuntimeError(
                f"{info.get('device')} ({info.get('backend_type')}) cannot render to {fmt} colour targets, which the "
                "G-buffer pass writes: the OpenGL driver lacks float colour buffers (GL_EXT_color_buffer_float / "
                "GL_ARB_color_buffer_float; Mesa's llvmpipe offers them with "
                "MESA_EXTENSION_OVERRIDE=+GL_ARB_color_buffer_float); or use a Vulkan, Metal or D3D12 adapter: "
                f"{NO_ADAPTER}"
            ) from None


def request_device(adapter=None, limits: str = "adapter", timestamps: bool = True) -> wgpu.GPUDevice:
    """A device on the preferred adapter (Vulkan, Metal or D3D12; wgpu's OpenGL backend
    where that is all there is: Renderer checks what its driver can do).  Raises
    RuntimeError when there is none.

    limits: 'adapter' (the adapter's largest textures and buffers) or 'default' (exactly
    WebGPU's default limits, gpu/limits.py: what a device made elsewhere may hold).
    timestamps: ask for timestamp-query where the adapter has it (AOResult.times_ms)."""
    if limits not in ("adapter", "default"):
        raise ValueError(f"limits must be 'adapter' or 'default', not {limits!r}")
    adapter = adapter or wgpu.gpu.request_adapter_sync(power_preference="high-performance")
    if adapter is None:
        raise RuntimeError(f"no wgpu adapter found: {NO_ADAPTER}")
    features = [f for f in ("timestamp-query",) if timestamps and f in adapter.features]
    if limits == "default":
        required = default_limits(adapter)
    else:
        required = {name: adapter.limits[name] for name in ("max-texture-dimension-2d", "max-buffer-size")}
    return adapter.request_device_sync(required_features=features, required_limits=required, label="hbao-wgpu")
