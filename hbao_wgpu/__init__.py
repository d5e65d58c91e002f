"""hbao-wgpu: horizon-based ambient occlusion on the GPU through wgpu-py.

import hbao_wgpu as hb
ao = hb.render_ao(mesh, hb.Camera(eye=(3, 2, 3), width=512, height=512))
"""

from __future__ import annotations

import os
import stat
import tempfile


def _private_runtime_dir() -> None:
    """Give XDG_RUNTIME_DIR a private, existing 0700 folder when it is unset or not an
    absolute path, before wgpu starts: wgpu-native's OpenGL probe connects to Wayland,
    and libwayland prints 'error: XDG_RUNTIME_DIR is invalid or not set' (twice) to
    stderr without it.  A folder of this user's alone holds no one else's display socket."""
    if os.environ.get("XDG_RUNTIME_DIR", "").startswith("/") or not hasattr(os, "getuid"):
        return  # set already, or no Wayland (Windows)
    path = os.path.join(tempfile.gettempdir(), f"hbao-wgpu-runtime-{os.getuid()}")
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError:
        return  # no writable temporary folder: leave the environment as it is
    st = os.lstat(path)  # lstat: a symlink planted by someone else is refused
    if stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) == 0o700:
        os.environ["XDG_RUNTIME_DIR"] = path


_private_runtime_dir()

from .camera import Camera, Projection  # noqa: E402 (after the environment is set)
from .scene import TriangleSoup, demo_camera, demo_scene, to_soup  # noqa: E402
from .settings import Settings  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "Settings",
    "Projection",
    "TriangleSoup",
    "Renderer",
    "AOResult",
    "render_ao",
    "render",
    "ao_from_gbuffer",
    "demo_scene",
    "demo_camera",
    "to_soup",
]


def __getattr__(name):
    # wgpu is imported on first use of the GPU parts, so settings and cameras
    # can be built (and validated) without a driver.
    if name in ("Renderer", "AOResult", "GpuMesh", "default_renderer"):
        from . import gpu

        return getattr(gpu, name)
    raise AttributeError(name)


def render(mesh, camera: Camera, settings: Settings | None = None, intermediates: bool = False):
    """Full result (AOResult: ao, raw_ao, gbuffer, times) on the default device."""
    from .gpu import default_renderer

    return default_renderer().render(mesh, camera, settings, intermediates=intermediates)


def render_ao(mesh, camera: Camera, settings: Settings | None = None):
    """Ambient occlusion of `mesh` seen from `camera`: (H, W) float32 in [0, 1], 1 = open.

    mesh: trimesh.Trimesh, trimesh.Scene, a file path trimesh loads, or a list of these.
    """
    return render(mesh, camera, settings).ao


def ao_from_gbuffer(
    normals=None, depth=None, projection=None, settings: Settings | None = None, intermediates=False, depth2=None
):
    """HBAO on your own G-buffer, or on a depth buffer alone; returns an AOResult.

    normals: (H, W, 3) view-space normals (OpenGL view space: the camera looks down
      -z); a zero vector marks background, any other is normalised, and one facing
      away from the camera is flipped.  None: derived from the depth on the GPU
      (wgsl/normals.wgsl; each axis takes the neighbour nearer in depth, so
      silhouettes do not smear); background is then a non-finite depth or the
      encoding's clear value ('ogl' 1.0, 'linear' 0.0).
    depth: (H, W), encoded as `settings.depth_encoding` says: 'ogl' (NDC depth
      (z_clip / w) * 0.5 + 0.5 of the OpenGL matrix, in [0, 1]) or 'linear' (view
      distance -z, > 0).  A surface depth outside that range is a ValueError.
      Required (so is projection); all three may be given by position as before.
    projection: a `Projection`, a `Camera`, or a (4, 4) OpenGL matrix: perspective
      (centred or off-centre, glm.perspective / glm.frustum) or orthographic (glm.ortho).
    depth2: Settings.layers = 2 only (and then required): (H, W), the depth of the
      nearest surface at least layer_separation x R behind the visible one, in the
      same encoding; background (nothing behind) as for depth alone.  Only its depth
      is used (the march reads layer 2's view z, not its normals).
    The rules in full: hbao_wgpu/gbuffer.py.
    """
    from .gpu import default_renderer

    return default_renderer().render_gbuffer_input(normals, depth, projection, settings, intermediates, depth2)
