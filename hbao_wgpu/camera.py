"""Cameras (perspective or orthographic): view and projection matrices (PyGLM) and
pixel-centre rays.

Conventions (used everywhere in the project, GPU and NumPy alike):

* View space is OpenGL's: the camera looks down -z, +y is up, +x is right;
  points in front of the camera have z < 0.
* Image rows go top to bottom: pixel (row i, col j) has its centre at NDC
  ``s = (j + 0.5) / W * 2 - 1`` and ``t = 1 - (i + 0.5) / H * 2``.
* ``proj_gl`` is the OpenGL matrix (clip z in [-w, w]: ``glm.perspective`` for a
  field-of-view camera, glm.frustum's layout from intrinsics, ``glm.ortho``); it
  defines the 'ogl' depth encoding (the HBAO report's).  The rasterizer uses a
  WebGPU-style matrix (clip z in [0, w], reversed Z: ``proj_reversed_z``), so the
  whole frustum [near, far] is drawn.
* A view point at NDC (s, t) with view z is ``origin(s, t) + dir(s, t) * -z``
  (`Projection.view_rays`): perspective rays start at the eye, orthographic ones
  are parallel (dir = (0, 0, -1)) and start on the plane through the eye.

Elsewhere: `Projection` (what the compute passes need of a projection) in
hbao_wgpu/projection.py, re-exported here; the guard band's camera and the nearest
visible depth in hbao_wgpu/frustum.py; what the rasteriser uploads and culls with
(`proj_reversed_z`, `camera_block`, `aabb_in_frustum`) in hbao_wgpu/gpu/raster_camera.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import cast

import numpy as np
from pyglm import glm

from . import checks
from .projection import Projection  # re-exported: `from hbao_wgpu.camera import Projection`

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
    return float(arr[0]), float(arr[1]), float(arr[2])


#: Conventions `Camera.from_intrinsics` reads (fx, fy, cx, cy) in: see its docstring.
CONVENTIONS = ("opencv", "opengl")
# The principal point may lie this many image sizes from the image centre (a
# lens-shifted view still sees its image; beyond, the NDC offset loses float32 bits).
PRINCIPAL_RANGE = 100.0
ORTHO_RANGE = DEPTH_RANGE  # half extents of an orthographic view, world units


def _fov_pixels(side: int) -> tuple[float, float]:
    """The focal lengths (pixels) that give a field of view in FOV_RANGE over `side` pixels."""
    return side / (2.0 * math.tan(math.radians(FOV_RANGE[1]) / 2.0)), side / (
        2.0 * math.tan(math.radians(FOV_RANGE[0]) / 2.0)
    )


def _pair(what: str, value, n: int) -> tuple:
    try:
        items = tuple(value)
    except TypeError:
        raise TypeError(f"camera {what} must be a sequence of {n} numbers, got {value!r}") from None
    if len(items) != n:
        raise ValueError(f"camera {what} must be {n} numbers, got {len(items)}: {value!r}")
    return items


def _checked_depths(near, far, ortho: bool) -> tuple[float, float]:
    near = checks.number("camera near", near, DEPTH_RANGE[0], DEPTH_RANGE[1], "world units")
    far = checks.number("camera far", far, DEPTH_RANGE[0], DEPTH_RANGE[1], "world units")
    if not far >= near * MIN_FAR_OVER_NEAR:
        raise ValueError(
            f"camera far must be at least {MIN_FAR_OVER_NEAR} x near ({near!r}), got {far!r}: "
            "a thinner depth range does not survive float32"
        )
    if far / near > MAX_FAR_OVER_NEAR and not ortho:
        raise ValueError(
            f"camera far/near = {far / near:.3g} is too large for a float32 projection: keep far/near "
            f"<= {MAX_FAR_OVER_NEAR:g} (raise near)"
        )
    return near, far


def _checked_intrinsics(intrinsics, width: int, height: int) -> tuple:
    fx, fy, cx, cy = _pair("intrinsics (fx, fy, cx, cy)", intrinsics, 4)
    out = []
    for name, v, side in (("fx", fx, width), ("fy", fy, height)):
        lo, hi = _fov_pixels(side)
        v = checks.number(f"camera intrinsics {name}", v, unit="pixels")
        if not lo <= v <= hi:
            raise ValueError(
                f"camera intrinsics {name} must be in [{lo:.4g}, {hi:.4g}] pixels for a {side}-pixel side "
                f"(a field of view in [{FOV_RANGE[0]}, {FOV_RANGE[1]}] degrees), got {v!r}"
            )
        out.append(v)
    for name, v, side in (("cx", cx, width), ("cy", cy, height)):
        v = checks.number(f"camera intrinsics {name}", v, unit="pixels")
        if not abs(v + 0.5 - side / 2) <= PRINCIPAL_RANGE * side:
            raise ValueError(
                f"camera intrinsics {name} = {v!r} puts the principal point more than {PRINCIPAL_RANGE:g} "
                f"image sizes ({side} pixels) from the image centre"
            )
        out.append(v)
    return tuple(out)


def _checked_ortho(ortho) -> tuple:
    items = _pair("ortho (half_width, half_height)", ortho, 2)
    return tuple(
        checks.number(f"camera ortho {n}", v, ORTHO_RANGE[0], ORTHO_RANGE[1], "world units")
        for n, v in zip(("half_width", "half_height"), items, strict=True)
    )


def _check_orientation(eye, target, up) -> None:
    with np.errstate(under="ignore"):  # tiny (subnormal) coordinates are valid input
        fwd = np.subtract(target, eye)
        dist = float(np.max(np.abs(fwd)))
        if dist == 0.0:
            raise ValueError("camera eye and target must differ")
        if not dist <= MAX_DISTANCE:
            raise ValueError(
                f"camera target is {dist:.3g} from the eye; at most {MAX_DISTANCE:g} world units (float32 view space)"
            )
        # unit vectors first, so huge or tiny coordinates neither overflow nor underflow
        f = fwd / dist
        f /= np.linalg.norm(f)
        u = np.asarray(up) / max(float(np.max(np.abs(up))), 1e-300)
        if np.linalg.norm(u) == 0.0:
            raise ValueError("camera up must not be the zero vector")
        u /= np.linalg.norm(u)
        if np.linalg.norm(np.cross(f, u)) <= 1e-12:
            raise ValueError("camera up must not be parallel to the view direction (target - eye)")


@dataclass(frozen=True)
class Camera:
    """A perspective or orthographic camera.

    eye, target, up: world-space points/vector (3 finite floats each; target at
      most 1e15 from the eye; up not parallel to target - eye).
    fov_y_deg: vertical field of view, degrees, in [0.001, 179]; default 60 (the
      HBAO report's): a centred perspective with square pixels.
    near, far: clip distances, world units, in [1e-15, 1e15] with
      1.0001 <= far/near <= 1e7 (what a float32 projection holds; an orthographic
      camera's depth is linear, so only far >= 1.0001 near); defaults 0.1 / 100.
    width, height: image size in pixels, 1..16384 (and the device limit).
    intrinsics: None, or (fx, fy, cx, cy), pixels, OpenCV convention (see
      `from_intrinsics`): a perspective with focal lengths fx, fy (fx != fy allowed)
      and principal point (cx, cy); fov_y_deg is then derived from fy.
    ortho: None, or (half_width, half_height), world units: an orthographic camera
      seeing [-half_width, half_width] x [-half_height, half_height] around the view
      axis (see `orthographic`); fov_y_deg is then unused.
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
    intrinsics: tuple | None = None
    ortho: tuple | None = None

    def __post_init__(self):
        for name in ("eye", "target", "up"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        for name in ("width", "height"):
            object.__setattr__(self, name, checks.integer(f"camera {name}", getattr(self, name), 1, MAX_SIDE))
        if self.intrinsics is not None and self.ortho is not None:
            raise ValueError("camera intrinsics and ortho exclude each other: a camera is perspective or orthographic")
        if self.intrinsics is not None:
            intr = _checked_intrinsics(self.intrinsics, self.width, self.height)
            object.__setattr__(self, "intrinsics", intr)
            object.__setattr__(self, "fov_y_deg", math.degrees(2.0 * math.atan(self.height / (2.0 * intr[1]))))
        if self.ortho is not None:
            object.__setattr__(self, "ortho", _checked_ortho(self.ortho))
        fov = checks.number("camera fov_y_deg", self.fov_y_deg, unit="degrees")
        if not FOV_RANGE[0] <= fov <= FOV_RANGE[1]:
            raise ValueError(f"camera fov_y_deg must be in [{FOV_RANGE[0]}, {FOV_RANGE[1]}] degrees, got {fov!r}")
        near, far = _checked_depths(self.near, self.far, self.ortho is not None)
        for name, v in (("fov_y_deg", fov), ("near", near), ("far", far)):
            object.__setattr__(self, name, v)
        _check_orientation(self.eye, self.target, self.up)

    # ----------------------------------------------------------- constructors
    @staticmethod
    def from_intrinsics(
        fx, fy, cx, cy, width, height, eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
        near=0.1, far=100.0, convention: str = "opencv",
    ) -> Camera:  # fmt: skip
        """A perspective camera from pinhole intrinsics, in pixels.

        convention 'opencv' (default): pixel coordinates (u, v) with the origin at the
          centre of the top-left pixel, +u right, +v down (pixel (row i, column j) has
          its centre at (j, i)); a view point (x, y, z) (OpenGL view space) lands at
          u = fx * x / -z + cx, v = -fy * y / -z + cy.  A centred camera has
          cx = (width - 1) / 2, cy = (height - 1) / 2.
        convention 'opengl': window coordinates, origin at the bottom-left corner of
          the image, +y up, pixel centres at half-integers (pixel (row i, column j) has
          its centre at (j + 0.5, height - i - 0.5)); the point lands at
          x_win = fx * x / -z + cx, y_win = fy * y / -z + cy.  Centred: cx = width / 2,
          cy = height / 2.
        eye, target, up, near, far: as for `Camera`.  fx != fy and an off-centre
        principal point are both allowed; the image is width x height pixels.
        """
        convention = checks.choice("camera convention", convention, CONVENTIONS)
        if convention == "opengl":
            w, h = (
                checks.integer("camera width", width, 1, MAX_SIDE),
                checks.integer("camera height", height, 1, MAX_SIDE),
            )
            cx = checks.number("camera intrinsics cx", cx, unit="pixels") - 0.5
            cy = h - checks.number("camera intrinsics cy", cy, unit="pixels") - 0.5
            width, height = w, h
        return Camera(eye, target, up, near=near, far=far, width=width, height=height, intrinsics=(fx, fy, cx, cy))

    @staticmethod
    def orthographic(
        half_width=None, half_height=None, *, eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
        near=0.1, far=100.0, width=512, height=512,
    ) -> Camera:  # fmt: skip
        """An orthographic camera seeing [-half_width, half_width] x [-half_height,
        half_height] (world units) around the view axis: parallel rays, from the
        plane through the eye.  Give either half extent and the other follows the
        image's aspect (square pixels), or both."""
        if half_width is None and half_height is None:
            raise ValueError("camera orthographic needs half_width or half_height (world units), got neither")
        w, h = checks.integer("camera width", width, 1, MAX_SIDE), checks.integer("camera height", height, 1, MAX_SIDE)
        if half_height is None:
            half_height = checks.number("camera ortho half_width", half_width, unit="world units") * h / w
        if half_width is None:
            half_width = checks.number("camera ortho half_height", half_height, unit="world units") * w / h
        return Camera(eye, target, up, near=near, far=far, width=w, height=h, ortho=(half_width, half_height))

    # ----------------------------------------------------------- matrices
    @property
    def aspect(self) -> float:
        """width / height as a float (not an integer division)."""
        return self.width / self.height

    @property
    def fov_y(self) -> float:
        """Vertical field of view in radians."""
        return math.radians(self.fov_y_deg)

    @property
    def kind(self) -> str:
        """'orthographic' or 'perspective'."""
        return "orthographic" if self.ortho is not None else "perspective"

    def view_matrix(self) -> glm.dmat4:
        # cast: pyglm's stubs before 2.8.5 type lookAt of dvec3 as a mat4; it is a dmat4
        return cast(glm.dmat4, glm.lookAt(glm.dvec3(*self.eye), glm.dvec3(*self.target), glm.dvec3(*self.up)))

    def proj_gl(self) -> glm.mat4:
        """OpenGL-style projection (clip z in [-w, w]): defines the seed's depth.
        glm.perspective for the fov camera (so its bits are what they always were),
        glm.ortho for an orthographic one, glm.frustum's layout from the intrinsics."""
        if self.ortho is not None:
            hw, hh = self.ortho
            return glm.ortho(-hw, hw, -hh, hh, self.near, self.far)
        if self.intrinsics is not None:
            return glm_mat4(self.exact_projection().matrix())
        return glm.perspective(self.fov_y, self.aspect, self.near, self.far)

    def exact_projection(self) -> Projection:
        """The projection in float64 from the camera's own parameters (the ray tracer's;
        the GPU gets `Projection.from_camera`, the float32 matrix's entries)."""
        n, f = self.near, self.far
        if self.ortho is not None:
            hw, hh = self.ortho
            return Projection(1.0 / hw, 1.0 / hh, -2.0 / (f - n), -(f + n) / (f - n), ortho=True)
        z = (-(f + n) / (f - n), -2.0 * f * n / (f - n))
        if self.intrinsics is None:
            th = math.tan(self.fov_y / 2.0)
            return Projection(1.0 / (th * self.aspect), 1.0 / th, *z)
        fx, fy, cx, cy = self.intrinsics
        w, h = self.width, self.height
        return Projection(2 * fx / w, 2 * fy / h, *z, p02=1.0 - 2 * (cx + 0.5) / w, p12=2 * (cy + 0.5) / h - 1.0)

    def view_np(self) -> np.ndarray:
        """(4, 4) float64 view matrix, row-major maths layout (M @ p)."""
        return np.array(self.view_matrix(), dtype=np.float64)

    def with_size(self, width: int, height: int) -> Camera:
        """The same view at another image size (intrinsics scale with the image)."""
        if self.intrinsics is None:
            return replace(self, width=width, height=height)
        fx, fy, cx, cy = self.intrinsics
        sx, sy = width / self.width, height / self.height
        return replace(
            self,
            width=width,
            height=height,
            intrinsics=(fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5),
        )

    # ----------------------------------------------------------- rays
    def pixel_ndc(self) -> tuple[np.ndarray, np.ndarray]:
        """NDC (s, t) of every pixel centre, each (H, W) float64."""
        j = (np.arange(self.width) + 0.5) / self.width * 2.0 - 1.0
        i = 1.0 - (np.arange(self.height) + 0.5) / self.height * 2.0
        s, t = np.meshgrid(j, i)
        return s, t

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space rays through pixel centres: (origins, directions (H, W, 3) unit
        float64).  origins is the eye, (3,), for a perspective camera, and (H, W, 3)
        points on the plane through the eye for an orthographic one (parallel rays);
        either broadcasts against directions.  A ray's parameter along its direction
        is the distance from its origin."""
        with np.errstate(under="ignore"):
            o_view, d_view = self.exact_projection().view_rays(*self.pixel_ndc())
            inv = np.linalg.inv(self.view_np())
            d_world = d_view @ inv[:3, :3].T
            d_world /= np.linalg.norm(d_world, axis=-1, keepdims=True)
            eye = np.array(self.eye, dtype=np.float64)
            return (eye if self.ortho is None else o_view @ inv[:3, :3].T + eye), d_world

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


def glm_mat4(m: np.ndarray) -> glm.mat4:
    """A (4, 4) maths-layout matrix as a PyGLM mat4 (float32, column-major)."""
    return glm.mat4(*np.asarray(m, np.float64).T.ravel().tolist())
