"""WebGPU's default limits, and devices that hold only them.

wgpu-py requests the adapter's maximum for every limit a caller does not name, so a
device made by hbao-wgpu has more room than one made elsewhere (pygfx's, a caller's
own for encode_ao), which may hold only the defaults every WebGPU implementation
guarantees.  `default_limits(adapter)` names each of them, so that the renderer can be
tested on such a device (tests: HBAO_TEST_LIMITS=default, see docs/portability.md).
"""

from __future__ import annotations

# The WebGPU specification's default ("guaranteed") limits, by wgpu-py's names.
WEBGPU_DEFAULT_LIMITS = {
    "max-texture-dimension-1d": 8192,
    "max-texture-dimension-2d": 8192,
    "max-texture-dimension-3d": 2048,
    "max-texture-array-layers": 256,
    "max-bind-groups": 4,
    "max-bind-groups-plus-vertex-buffers": 24,
    "max-bindings-per-bind-group": 1000,
    "max-dynamic-uniform-buffers-per-pipeline-layout": 8,
    "max-dynamic-storage-buffers-per-pipeline-layout": 4,
    "max-sampled-textures-per-shader-stage": 16,
    "max-samplers-per-shader-stage": 16,
    "max-storage-buffers-per-shader-stage": 8,
    "max-storage-textures-per-shader-stage": 4,
    "max-uniform-buffers-per-shader-stage": 12,
    "max-uniform-buffer-binding-size": 65536,
    "max-storage-buffer-binding-size": 134217728,
    "min-uniform-buffer-offset-alignment": 256,
    "min-storage-buffer-offset-alignment": 256,
    "max-vertex-buffers": 8,
    "max-buffer-size": 268435456,
    "max-vertex-attributes": 16,
    "max-vertex-buffer-array-stride": 2048,
    "max-inter-stage-shader-variables": 16,
    "max-color-attachments": 8,
    "max-color-attachment-bytes-per-sample": 32,
    "max-compute-workgroup-storage-size": 16384,
    "max-compute-invocations-per-workgroup": 256,
    "max-compute-workgroup-size-x": 256,
    "max-compute-workgroup-size-y": 256,
    "max-compute-workgroup-size-z": 64,
    "max-compute-workgroups-per-dimension": 65535,
}


def default_limits(adapter) -> dict:
    """Every limit the adapter reports that WebGPU has a default for, at that default
    (or at the adapter's own value where the adapter offers less room: a `min-`
    alignment above the default, a `max-` below it), so that a device requested with
    them holds no more than any WebGPU device is guaranteed."""
    have = adapter.limits
    out = {}
    for name, default in WEBGPU_DEFAULT_LIMITS.items():
        if name not in have:
            continue
        got = int(have[name])
        if got == 0:  # a limit the adapter does not report (wgpu-native leaves it 0)
            continue
        out[name] = max(default, got) if name.startswith("min-") else min(default, got)
    return out
