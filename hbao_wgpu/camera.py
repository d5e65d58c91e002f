"""Pinhole camera: view and projection matrices (PyGLM) and pixel-centre rays.

Conventions (used everywhere in the project, GPU and NumPy alike):

* View space is OpenGL's: the camera looks down -z, +y is up, +x is right;
  points in front of the camera have z < 0.
* Image rows go top to bottom: pixel (row i, col j) has its centre at NDC
  ``s = (j + 0.5) / W * 2 - 1`` and ``t = 1 - (i + 0.5) / H * 2``.
* ``proj_gl`` is ``glm.perspective`` (clip z in [-w, w]); it defines the seed's
  depth encoding.  The rasterizer uses a WebGPU-style matrix (clip z in [0, w],
  reversed Z: ``gpu.proj_reversed_z``), so the whole frustum [near, far] is drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pyglm import glm

# The largest image side we accept before asking the device; the device limit
# (max-texture-dimension-2d) is checked again when rendering.
MAX_SIDE = 16384


def _vec3(name: str, value) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"camera {name} must be 3 finite numbers, got {value!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Camera:
    """A perspective camera.

    eye, target, up: world-space points/vector (3 finite floats each).
    fov_y_deg: vertical field of view, degrees, in (0, 180); default 60 (the seed's).
    near, far: clip distances, world units, 0 < near < far; defaults 0.1 / 100.
    width, height: image size in pixels, 1..16384 (and the device limit).
    """

    eye: tuple = (0.0, 0.0, 5.0)
    target: tuple = (0.0, 0.0, 0.0)
    up: tuple = (0.0, 1.0, 0.0)
    fov_y_deg: float = 60.0
    near: float = 0.1
    far: float = 100.0
    width: int = 512
    height: int = 512

    def __post_init__(self):
        for name in ("eye", "target", "up"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= MAX_SIDE:
                raise ValueError(f"camera {name} must be an integer in [1, {MAX_SIDE}], got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("fov_y_deg", "near", "far"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ValueError(f"camera {name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not 0.0 < self.fov_y_deg < 180.0:
            raise ValueError(f"camera fov_y_deg must be in (0, 180) degrees, got {self.fov_y_deg}")
        if not self.near > 0.0:
            raise ValueError(f"camera near must be > 0, got {self.near}")
        if not self.far > self.near:
            raise ValueError(f"camera far must be > near ({self.near}), got {self.far}")
        with np.errstate(under="ignore"):  # tiny (subnormal) coordinates are valid input
            fwd = np.subtract(self.target, self.eye)
            if np.linalg.norm(fwd) == 0.0:
                raise ValueError("camera eye and target must differ")
            up_n = max(float(np.linalg.norm(self.up)), 1e-300)
            if np.linalg.norm(np.cross(fwd, self.up)) <= 1e-12 * np.linalg.norm(fwd) * up_n:
                raise ValueError("camera up must not be parallel to the view direction (target - eye)")

    # ----------------------------------------------------------- matrices
    @property
    def aspect(self) -> float:
        """width / height as a float (not an integer division)."""
        return self.width / self.height

    @property
    def fov_y(self) -> float:
        """Vertical field of view in radians."""
        return math.radians(self.fov_y_deg)

    def view_matrix(self) -> glm.mat4:
        return glm.lookAt(glm.dvec3(*self.eye), glm.dvec3(*self.target), glm.dvec3(*self.up))

    def proj_gl(self) -> glm.mat4:
        """OpenGL-style projection (clip z in [-w, w]): defines the seed's depth."""
        return glm.perspective(self.fov_y, self.aspect, self.near, self.far)

    def view_np(self) -> np.ndarray:
        """(4, 4) float64 view matrix, row-major maths layout (M @ p)."""
        return np.array(self.view_matrix(), dtype=np.float64)

    def with_size(self, width: int, height: int) -> Camera:
        return Camera(self.eye, self.target, self.up, self.fov_y_deg, self.near, self.far, width, height)

    # ----------------------------------------------------------- rays
    def pixel_ndc(self) -> tuple[np.ndarray, np.ndarray]:
        """NDC (s, t) of every pixel centre, each (H, W) float64."""
        j = (np.arange(self.width) + 0.5) / self.width * 2.0 - 1.0
        i = 1.0 - (np.arange(self.height) + 0.5) / self.height * 2.0
        s, t = np.meshgrid(j, i)
        return s, t

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space rays through pixel centres.

        Returns (origin (3,), directions (H, W, 3) unit float64).  A ray's
        parameter along the direction is the distance from the eye.
        """
        s, t = self.pixel_ndc()
        th = math.tan(self.fov_y / 2.0)
        with np.errstate(under="ignore"):
            return self._rays(s, t, th)

    def _rays(self, s, t, th):
        d_view = np.stack([s * th * self.aspect, t * th, -np.ones_like(s)], axis=-1)
        inv = np.linalg.inv(self.view_np())
        d_world = d_view @ inv[:3, :3].T
        d_world /= np.linalg.norm(d_world, axis=-1, keepdims=True)
        return np.array(self.eye, dtype=np.float64), d_world

    @staticmethod
    def orbit(center, radius: float, azimuth_deg: float, elevation_deg: float, **kw) -> Camera:
        """A camera on a sphere of `radius` around `center`, looking at it."""
        c = np.asarray(center, dtype=np.float64)
        az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
        with np.errstate(under="ignore"):  # subnormal angles underflow harmlessly to 0
            eye = c + radius * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        up = (0.0, 1.0, 0.0) if abs(elevation_deg) < 89.0 else (0.0, 0.0, -1.0 if elevation_deg > 0 else 1.0)
        kw.setdefault("near", radius * 0.01)
        kw.setdefault("far", radius * 4.0)
        return Camera(eye=tuple(eye), target=tuple(c), up=up, **kw)

    @staticmethod
    def around_bounds(
        bounds, azimuth_deg: float, elevation_deg: float, distance: float = 2.5, center=None, **kw
    ) -> Camera:
        """An orbit camera framing an axis-aligned box (2, 3): it looks at the box's
        centre (or `center`) from `distance` bounding radii (half the box diagonal;
        1 for a point), near/far as `orbit` sets them.  The CLI's and the batch's
        auto-framed cameras are this one."""
        lo, hi = np.asarray(bounds, np.float64)
        c = (lo + hi) / 2 if center is None else np.asarray(center, np.float64)
        radius = float(np.linalg.norm(hi - lo) / 2) or 1.0
        return Camera.orbit(c, distance * radius, azimuth_deg, elevation_deg, **kw)
