"""The GPU layer: the device (`device`), shader loading (`shaders`), resources kept
between calls (`resources`), one object per pass (`passes`) and the `Renderer` that
runs them (`renderer`)."""

from __future__ import annotations

import threading

from .device import request_device
from .passes import GpuMesh
from .renderer import AOResult, PendingRender, Renderer
from .resources import NOISE_SIZE
from .shaders import shader_source

__all__ = [
    "AOResult",
    "GpuMesh",
    "NOISE_SIZE",
    "PendingRender",
    "Renderer",
    "default_renderer",
    "request_device",
    "shader_source",
]

_default_renderer: Renderer | None = None
_default_lock = threading.Lock()


def default_renderer() -> Renderer:
    """The process-wide Renderer (one device), created once on first use, also when
    several threads ask at the same time."""
    global _default_renderer
    with _default_lock:
        if _default_renderer is None:
            _default_renderer = Renderer()
        return _default_renderer
