"""Pinhole camera: view and projection matrices (PyGLM) and pixel-centre rays.

Conventions (used everywhere in the project, GPU and NumPy alike):

* View space is OpenGL's: the camera looks down -z, +y is up, +x is right;
  points in front of the camera have z < 0.
* Image rows go top to bottom: pixel (row i, col j) has its centre at NDC
  ``s = (j + 0.5) / W * 2 - 1`` and ``t = 1 - (i + 0.5) / H * 2``.
* ``proj_gl`` is ``glm.perspective`` (clip z in [-w, w]); it defines the 'ogl'
  depth encoding (the HBAO report's).  The rasterizer uses a WebGPU-style matrix
  (clip z in [0, w], reversed Z: ``proj_reversed_z``), so the whole frustum
  [near, far] is drawn.

Also here: `Projection` (what the compute passes need of a projection) and the
camera maths the GPU layer uploads (`camera_block`, `mat4_bytes`) or culls with
(`aabb_in_frustum`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pyglm import glm

from . import checks

# The largest image side we accept before asking the device; the device limit
# (max-texture-dimension-2d) is checked again when rendering.
MAX_SIDE = 16384
# What a float32 projection can hold (tests/gpu/test_hard_cases.py and
# tests/cpu/test_camera.py guard each bound): glm builds the matrix in float32, so
# tan(fov/2) must stay finite and positive after rounding; 2 f n / (f - n) must
# neither overflow nor underflow; -(f+n)/(f-n) rounds to -1 (far = infinity)
# once far/near passes about 3.4e7; and f - n must not round to 0.
FOV_RANGE = (1e-3, 179.0)  # degrees
DEPTH_RANGE = (1e-15, 1e15)  # near and far, world units
MIN_FAR_OVER_NEAR = 1.0001
MAX_FAR_OVER_NEAR = 1e7
MAX_DISTANCE = 1e15  # |target - eye|, world units


def _vec3(name: str, value) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"camera {name} must be 3 finite numbers, got {value!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Camera:
    """A perspective camera.

    eye, target, up: world-space points/vector (3 finite floats each; target at
      most 1e15 from the eye; up not parallel to target - eye).
    fov_y_deg: vertical field of view, degrees, in [0.001, 179]; default 60 (the
      HBAO report's).
    near, far: clip distances, world units, in [1e-15, 1e15] with
      1.0001 <= far/near <= 1e7 (what a float32 projection holds); defaults 0.1 / 100.
    width, height: image size in pixels, 1..16384 (and the device limit).
    Wrong types raise TypeError, bad values ValueError.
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
            object.__setattr__(self, name, checks.integer(f"camera {name}", getattr(self, name), 1, MAX_SIDE))
        fov = checks.number("camera fov_y_deg", self.fov_y_deg, unit="degrees")
        if not FOV_RANGE[0] <= fov <= FOV_RANGE[1]:
            raise ValueError(f"camera fov_y_deg must be in [{FOV_RANGE[0]}, {FOV_RANGE[1]}] degrees, got {fov!r}")
        near = checks.number("camera near", self.near, DEPTH_RANGE[0], DEPTH_RANGE[1], "world units")
        far = checks.number("camera far", self.far, DEPTH_RANGE[0], DEPTH_RANGE[1], "world units")
        if not far >= near * MIN_FAR_OVER_NEAR:
            raise ValueError(
                f"camera far must be at least {MIN_FAR_OVER_NEAR} x near ({near!r}), got {far!r}: "
                "a thinner depth range does not survive float32"
            )
        if far / near > MAX_FAR_OVER_NEAR:
            raise ValueError(
                f"camera far/near = {far / near:.3g} is too large for a float32 projection: keep far/near "
                f"<= {MAX_FAR_OVER_NEAR:g} (raise near)"
            )
        for name, v in (("fov_y_deg", fov), ("near", near), ("far", far)):
            object.__setattr__(self, name, v)
        self._check_orientation()

    def _check_orientation(self):
        with np.errstate(under="ignore"):  # tiny (subnormal) coordinates are valid input
            fwd = np.subtract(self.target, self.eye)
            dist = float(np.max(np.abs(fwd)))
            if dist == 0.0:
                raise ValueError("camera eye and target must differ")
            if not dist <= MAX_DISTANCE:
                raise ValueError(
                    f"camera target is {dist:.3g} from the eye; at most {MAX_DISTANCE:g} world units "
                    "(float32 view space)"
                )
            # unit vectors first, so huge or tiny coordinates neither overflow nor underflow
            f = fwd / dist
            f /= np.linalg.norm(f)
            up = np.asarray(self.up) / max(float(np.max(np.abs(self.up))), 1e-300)
            if np.linalg.norm(up) == 0.0:
                raise ValueError("camera up must not be the zero vector")
            up /= np.linalg.norm(up)
            if np.linalg.norm(np.cross(f, up)) <= 1e-12:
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
        """OpenGL-style projection (clip z in [-w, w]): defines the 'ogl' depth encoding."""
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


@dataclass(frozen=True)
class Projection:
    """A symmetric perspective projection, OpenGL conventions (glm.perspective):
    the entries the compute passes need.

    p00 = 1 / (tan(fov/2) * aspect), p11 = 1 / tan(fov/2), p22 = -(f+n)/(f-n),
    p23 = -2 f n / (f-n) (row-major maths indices, 0-based).  Validated on
    construction: p00, p11 > 0, p22 < -1, p23 < 0 (so 0 < near < far), all finite
    and within float32 range; wrong types raise TypeError, bad values ValueError.
    """

    p00: float
    p11: float
    p22: float
    p23: float

    def __post_init__(self):
        for name in ("p00", "p11", "p22", "p23"):
            v = checks.number(f"projection {name}", getattr(self, name))
            if not (v == 0.0 or F32_TINY <= abs(v) <= F32_MAX):
                raise ValueError(f"projection {name} = {v!r} is outside float32 range [{F32_TINY:g}, {F32_MAX:g}]")
            object.__setattr__(self, name, v)
        if not (self.p00 > 0 and self.p11 > 0):
            raise ValueError(
                f"projection p00 = {self.p00!r} and p11 = {self.p11!r} must be > 0 "
                "(1 / (tan(fov/2) * aspect) and 1 / tan(fov/2))"
            )
        if not (self.p22 < -1.0 and np.float32(self.p22) < -1.0):
            # -(f+n)/(f-n) rounds to -1 in float32 once far/near > ~3.4e7: far would be 1/0
            raise ValueError(
                f"projection p22 = {self.p22!r} must be < -1: far/near is too large for a float32 "
                "projection, or the matrix is not a perspective one (keep far/near below about 1e7)"
            )
        if not self.p23 < 0.0:
            raise ValueError(f"projection p23 = {self.p23!r} must be < 0 (-2 f n / (f - n) with 0 < near < far)")

    @property
    def near(self) -> float:
        return self.p23 / (self.p22 - 1.0)

    @property
    def far(self) -> float:
        return self.p23 / (self.p22 + 1.0)

    @staticmethod
    def from_camera(camera: Camera) -> Projection:
        return Projection.from_matrix(np.array(camera.proj_gl(), dtype=np.float64))

    @staticmethod
    def from_matrix(m) -> Projection:
        """From a (4, 4) OpenGL-style perspective matrix in row-major maths layout
        (the matrix M with clip = M @ [x, y, z, 1])."""
        try:
            m = np.asarray(m, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise TypeError(f"projection must be a (4, 4) matrix of numbers, got {type(m).__name__}: {e}") from None
        if m.shape != (4, 4):
            raise ValueError(f"projection must be a (4, 4) matrix, got shape {m.shape}")
        if not np.all(np.isfinite(m)):
            raise ValueError(f"projection matrix entries must be finite, got {m.tolist()}")
        expect_zero = [(0, 1), (0, 2), (0, 3), (1, 0), (1, 2), (1, 3), (2, 0), (2, 1), (3, 0), (3, 1), (3, 3)]
        if any(abs(m[i, j]) > 1e-6 * max(1.0, abs(m[0, 0])) for i, j in expect_zero) or abs(m[3, 2] + 1) > 1e-6:
            raise ValueError(
                "projection must be a symmetric OpenGL perspective matrix (glm.perspective "
                "layout: only [0,0], [1,1], [2,2], [2,3] free and [3,2] = -1); "
                "off-centre or orthographic projections are not supported"
            )
        return Projection(float(m[0, 0]), float(m[1, 1]), float(m[2, 2]), float(m[2, 3]))


F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).tiny)


# ----------------------------------------------------------- for the GPU layer
def mat4_bytes(m) -> bytes:
    """A PyGLM matrix (float or double) as WGSL mat4x4<f32> bytes (column-major)."""
    with np.errstate(under="ignore"):  # entries like 1e-88 (rounding in lookAt) become 0 in float32
        return np.ascontiguousarray(np.array(m, dtype=np.float64).T, dtype=np.float32).tobytes()


def proj_reversed_z(camera: Camera):
    """The rasterizer's projection: reversed Z (near -> depth 1, far -> 0, clip z in
    [0, w]), i.e. glm.perspectiveZO with near and far swapped.  float32 depth then
    keeps its relative precision all the way to far, so a surface just inside far
    is drawn (tests/gpu/test_pipeline.py::test_whole_frustum_is_drawn)."""
    return glm.perspectiveZO(camera.fov_y, camera.aspect, camera.far, camera.near)


def camera_block(camera: Camera, origin=None) -> bytes:
    """The `Camera` uniform of wgsl/gbuffer.wgsl: view, proj_zo (reversed Z), proj_gl.
    `origin` (float64, world) is the point the uploaded vertices are relative to: it
    is folded into the view matrix in float64, so only camera-relative coordinates
    reach float32."""
    view = camera.view_matrix()
    if origin is not None:
        view = view * glm.translate(glm.dvec3(*np.asarray(origin, np.float64)))
    return b"".join(mat4_bytes(m) for m in (view, proj_reversed_z(camera), camera.proj_gl()))


def aabb_in_frustum(bounds, camera: Camera) -> bool:
    """False only when the box (2, 3) lies wholly outside one plane of the camera's
    clip volume (WebGPU: -w <= x, y <= w, 0 <= z <= w); conservative, so a part that
    may cover a pixel is always drawn (tests/gpu/test_effects.py, culling tests)."""
    lo, hi = np.asarray(bounds, np.float64)
    corners = np.array(
        [[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2], 1.0] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    # the rasterizer's (reversed-Z) matrix, so the test agrees with what is drawn near far
    m = np.array(proj_reversed_z(camera), np.float64) @ camera.view_np()
    c = corners @ m.T
    x, y, z, w = c.T
    outside = np.all(x < -w) or np.all(x > w) or np.all(y < -w) or np.all(y > w) or np.all(z < 0) or np.all(z > w)
    return not outside
