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

Also here: `Projection` (what the compute passes need of a projection) and the
camera maths the GPU layer uploads (`camera_block`, `mat4_bytes`) or culls with
(`aabb_in_frustum`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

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

    def view_matrix(self) -> glm.mat4:
        return glm.lookAt(glm.dvec3(*self.eye), glm.dvec3(*self.target), glm.dvec3(*self.up))

    def proj_gl(self) -> glm.mat4:
        """OpenGL-style projection (clip z in [-w, w]): defines the seed's depth.
        glm.perspective for the fov camera (so its bits are what they always were),
        glm.ortho for an orthographic one, glm.frustum's layout from the intrinsics."""
        if self.ortho is not None:
            hw, hh = self.ortho
            return glm.ortho(-hw, hw, -hh, hh, self.near, self.far)
        if self.intrinsics is not None:
            return _glm(self.exact_projection().matrix())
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


def _glm(m: np.ndarray) -> glm.mat4:
    """A (4, 4) maths-layout matrix as a PyGLM mat4 (float32, column-major)."""
    return glm.mat4(*np.asarray(m, np.float64).T.ravel().tolist())


# Projection entries that must be 0 (row, column; maths layout), per kind; [3] holds
# (0, 0, -1, 0) for a perspective and (0, 0, 0, 1) for an orthographic matrix.
_ZERO = {
    False: [(0, 1), (0, 3), (1, 0), (1, 3), (2, 0), (2, 1)],
    True: [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)],
}


@dataclass(frozen=True)
class Projection:
    """An OpenGL projection (clip z in [-w, w]), perspective or orthographic: the
    entries the compute passes need (row-major maths indices, 0-based).

    Perspective (glm.perspective, glm.frustum): p00, p11 > 0 the x and y scales,
    p02, p12 the off-centre terms (glm.frustum's (r+l)/(r-l), (t+b)/(t-b); 0 when
    centred), p22 = -(f+n)/(f-n) < -1, p23 = -2 f n / (f-n) < 0, row 3 = (0, 0, -1, 0):
    NDC s = p00 x / -z - p02.
    Orthographic (glm.ortho, ortho=True): p00, p11 > 0, p03, p13 the offsets,
    p22 = -2/(f-n) < 0, p23 = -(f+n)/(f-n) < -1 (so 0 < near < far), row 3 =
    (0, 0, 0, 1): NDC s = p00 x + p03.
    Validated on construction: all finite and within float32 range; wrong types
    raise TypeError, bad values ValueError.
    """

    p00: float
    p11: float
    p22: float
    p23: float
    p02: float = 0.0
    p12: float = 0.0
    p03: float = 0.0
    p13: float = 0.0
    ortho: bool = False

    def __post_init__(self):
        object.__setattr__(self, "ortho", checks.boolean("projection ortho", self.ortho))
        for name in ("p00", "p11", "p22", "p23", "p02", "p12", "p03", "p13"):
            v = checks.number(f"projection {name}", getattr(self, name))
            if not (v == 0.0 or F32_TINY <= abs(v) <= F32_MAX):
                raise ValueError(f"projection {name} = {v!r} is outside float32 range [{F32_TINY:g}, {F32_MAX:g}]")
            object.__setattr__(self, name, v)
        if not (self.p00 > 0 and self.p11 > 0):
            raise ValueError(
                f"projection p00 = {self.p00!r} and p11 = {self.p11!r} must be > 0 "
                "(the x and y scales: 2 fx / width and 2 fy / height, 1 / half extent orthographic)"
            )
        if self.ortho:
            self._check_ortho()
        else:
            self._check_perspective()

    def _check_perspective(self):
        if self.p03 != 0.0 or self.p13 != 0.0:
            raise ValueError(f"projection p03, p13 = {self.p03!r}, {self.p13!r} must be 0 in a perspective projection")
        if not (self.p22 < -1.0 and np.float32(self.p22) < -1.0):
            # -(f+n)/(f-n) rounds to -1 in float32 once far/near > ~3.4e7: far would be 1/0
            raise ValueError(
                f"projection p22 = {self.p22!r} must be < -1: far/near is too large for a float32 "
                "projection, or the matrix is not a perspective one (keep far/near below about 1e7)"
            )
        if not self.p23 < 0.0:
            raise ValueError(f"projection p23 = {self.p23!r} must be < 0 (-2 f n / (f - n) with 0 < near < far)")

    def _check_ortho(self):
        if self.p02 != 0.0 or self.p12 != 0.0:
            raise ValueError(
                f"projection p02, p12 = {self.p02!r}, {self.p12!r} must be 0 in an orthographic projection"
            )
        if not (self.p22 < 0.0 and self.p23 < -1.0):
            raise ValueError(
                f"orthographic projection p22 = {self.p22!r} must be < 0 and p23 = {self.p23!r} < -1 "
                "(-2 / (f - n) and -(f + n) / (f - n) with 0 < near < far: view z = 0 marks background)"
            )

    @property
    def near(self) -> float:
        return (self.p23 + 1.0) / self.p22 if self.ortho else self.p23 / (self.p22 - 1.0)

    @property
    def far(self) -> float:
        return (self.p23 - 1.0) / self.p22 if self.ortho else self.p23 / (self.p22 + 1.0)

    @property
    def ndc_shift(self) -> tuple[float, float]:
        """(a, b) with view x = (s + a) / p00 times -z (perspective) or times 1 (orthographic)."""
        return (-self.p03, -self.p13) if self.ortho else (self.p02, self.p12)

    def view_rays(self, s, t) -> tuple[np.ndarray, np.ndarray]:
        """View-space rays through NDC (s, t), float64 (..., 3): (origin, direction),
        direction z = -1, so the point at view z is origin + direction * -z.
        Perspective: origin 0; orthographic: direction (0, 0, -1), origin on z = 0."""
        s, t = np.broadcast_arrays(np.asarray(s, np.float64), np.asarray(t, np.float64))
        a, b = self.ndc_shift
        xy = np.stack([(s + a) / self.p00, (t + b) / self.p11], axis=-1)
        zero, one = np.zeros(s.shape + (1,)), np.ones(s.shape + (1,))
        if self.ortho:
            return np.concatenate([xy, zero], -1), np.concatenate([zero, zero, -one], -1)
        return np.zeros(s.shape + (3,)), np.concatenate([xy, -one], -1)

    def pixel_rays(self, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
        """`view_rays` through the pixel centres of a width x height image, (H, W, 3) each."""
        s = (np.arange(width) + 0.5) / width * 2.0 - 1.0
        t = 1.0 - (np.arange(height) + 0.5) / height * 2.0
        return self.view_rays(s[None, :], t[:, None])

    def matrix(self) -> np.ndarray:
        """The (4, 4) float64 OpenGL matrix, maths layout."""
        m = np.zeros((4, 4))
        m[0, 0], m[1, 1], m[2, 2], m[2, 3] = self.p00, self.p11, self.p22, self.p23
        m[0, 2], m[1, 2], m[0, 3], m[1, 3] = self.p02, self.p12, self.p03, self.p13
        m[3, 2:] = (0.0, 1.0) if self.ortho else (-1.0, 0.0)
        return m

    @staticmethod
    def from_camera(camera: Camera) -> Projection:
        return Projection.from_matrix(np.array(camera.proj_gl(), dtype=np.float64))

    @staticmethod
    def from_matrix(m) -> Projection:
        """From a (4, 4) OpenGL projection matrix in row-major maths layout (the matrix
        M with clip = M @ [x, y, z, 1]): a perspective one, centred or off-centre
        (glm.perspective, glm.frustum), or an orthographic one (glm.ortho)."""
        try:
            m = np.asarray(m, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise TypeError(f"projection must be a (4, 4) matrix of numbers, got {type(m).__name__}: {e}") from None
        if m.shape != (4, 4):
            raise ValueError(f"projection must be a (4, 4) matrix, got shape {m.shape}")
        if not np.all(np.isfinite(m)):
            raise ValueError(f"projection matrix entries must be finite, got {m.tolist()}")
        tol = 1e-6 * max(1.0, abs(m[0, 0]))
        ortho = bool(np.all(np.abs(m[3] - (0, 0, 0, 1)) <= 1e-6))
        persp = bool(np.all(np.abs(m[3] - (0, 0, -1, 0)) <= 1e-6))
        if not (ortho or persp) or any(abs(m[i, j]) > tol for i, j in _ZERO[ortho]):
            raise ValueError(
                "projection must be an OpenGL perspective matrix (glm.perspective or glm.frustum layout: "
                "[0,0], [0,2], [1,1], [1,2], [2,2], [2,3] free, row 3 = (0, 0, -1, 0)) or an orthographic one "
                "(glm.ortho: [0,0], [0,3], [1,1], [1,3], [2,2], [2,3] free, row 3 = (0, 0, 0, 1)); "
                f"got {np.round(m, 6).tolist()}"
            )
        free = (m[0, 3], m[1, 3]) if ortho else (m[0, 2], m[1, 2])
        kw = {"p03": free[0], "p13": free[1]} if ortho else {"p02": free[0], "p12": free[1]}
        return Projection(
            float(m[0, 0]),
            float(m[1, 1]),
            float(m[2, 2]),
            float(m[2, 3]),
            ortho=ortho,
            **{k: float(v) for k, v in kw.items()},
        )


F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).tiny)


# ----------------------------------------------------------- for the GPU layer
def mat4_bytes(m) -> bytes:
    """A PyGLM matrix (float or double) as WGSL mat4x4<f32> bytes (column-major)."""
    with np.errstate(under="ignore"):  # entries like 1e-88 (rounding in lookAt) become 0 in float32
        return np.ascontiguousarray(np.array(m, dtype=np.float64).T, dtype=np.float32).tobytes()


def proj_reversed_z(camera: Camera):
    """The rasterizer's projection: reversed Z (near -> depth 1, far -> 0, clip z in
    [0, w]), i.e. glm.perspectiveZO (glm.orthoZO) with near and far swapped; x, y and
    w rows as in `Camera.proj_gl`.  float32 depth then keeps its relative precision
    all the way to far, so a surface just inside far is drawn
    (tests/gpu/test_gbuffer.py::test_whole_frustum_is_drawn)."""
    n, f = camera.near, camera.far
    if camera.ortho is not None:
        hw, hh = camera.ortho
        return glm.orthoZO(-hw, hw, -hh, hh, f, n)
    if camera.intrinsics is not None:
        m = camera.exact_projection().matrix()
        m[2, 2:] = (n / (f - n), n * f / (f - n))  # perspectiveZO(.., f, n)'s z row: z = -n -> 1, -f -> 0
        return _glm(m)
    return glm.perspectiveZO(camera.fov_y, camera.aspect, camera.far, camera.near)


def ao_resolution_clip(width: int, height: int, factor: int) -> tuple[float, float, float, float]:
    """(sx, sy, ox, oy): the clip-space map x' = sx x + ox w, y' = sy y + oy w that takes
    the rasteriser from a width x height image to its AO resolution ceil(size / factor)
    so that AO texel i's centre (i + 1/2) sees the ray of full-resolution texel factor i's
    centre (factor i + 1/2), the texel downsample.wgsl takes: x_ao = (x_full - 1/2) /
    factor + 1/2 in pixels, with NDC y up and pixel rows down (hence oy's sign).  Where
    factor does not divide the size the AO image reaches past the full one; every AO
    texel's sample point still lies inside it.  (1, 1, 0, 0) at factor 1.  The layer-2
    peel renders with it (PeelPass; tests/cpu/test_settings_camera.py::
    test_ao_resolution_clip_puts_each_ao_texel_on_its_source_texel checks the map,
    tests/gpu/test_layers.py::test_low_resolution_peel_samples_layer_one_texels the
    rasterised result)."""
    f = int(factor)
    lw, lh = -(-width // f), -(-height // f)
    sx, sy = width / (f * lw), height / (f * lh)
    return sx, sy, (width + f - 1) / (f * lw) - 1.0, 1.0 - (height + f - 1) / (f * lh)


def camera_block(camera: Camera, origin=None, factor: int = 1) -> bytes:
    """The `Camera` uniform of wgsl/gbuffer.wgsl: view, proj_zo (reversed Z), proj_gl.
    `origin` (float64, world) is the point the uploaded vertices are relative to: it
    is folded into the view matrix in float64, so only camera-relative coordinates
    reach float32.  `factor` > 1: proj_zo rasterises at the AO resolution instead
    (ao_resolution_clip, folded in in float64; its z and w rows, so the depths, stay)."""
    view = camera.view_matrix()
    if origin is not None:
        o = np.asarray(origin, np.float64)
        # pyglm's stubs type dmat4 * dmat4 as a mat4x2: the product is a dmat4
        view = view * glm.translate(glm.dvec3(float(o[0]), float(o[1]), float(o[2])))  # type: ignore[assignment]
    proj = proj_reversed_z(camera)
    if factor > 1:
        sx, sy, ox, oy = ao_resolution_clip(camera.width, camera.height, factor)
        m = np.array(proj, np.float64)  # maths layout: rows x, y, z, w of clip space
        m[0], m[1] = sx * m[0] + ox * m[3], sy * m[1] + oy * m[3]
        proj = _glm(m)
    return b"".join(mat4_bytes(m) for m in (view, proj, camera.proj_gl()))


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


# ----------------------------------------------------------- guard band
def padded_camera(camera: Camera, margin: int) -> Camera:
    """The camera of the image widened by `margin` pixels on every side (Settings.guard_band):
    (width + 2 margin) x (height + 2 margin) pixels whose inner width x height pixels see
    the rays of `camera`'s own pixels (the x and y rows of the projection scale by
    width / (width + 2 margin) and height / (height + 2 margin); near, far and so the
    depth encoding stay).  A perspective camera becomes its intrinsics (focal lengths
    unchanged, principal point moved by the margin); an orthographic one widens its half
    extents.  margin 0 returns `camera` itself, so a render without the band is the
    one it always was (tests/cpu/test_guard_band.py::test_inner_rays_are_the_cameras)."""
    m = checks.integer("guard band margin", margin, 0)
    if m == 0:
        return camera
    w, h = camera.width + 2 * m, camera.height + 2 * m
    try:
        if camera.ortho is not None:
            hw, hh = camera.ortho
            return replace(camera, width=w, height=h, ortho=(hw * w / camera.width, hh * h / camera.height))
        if camera.intrinsics is not None:
            fx, fy, cx, cy = camera.intrinsics
        else:  # glm.perspective's camera: square pixels, centred
            fy = camera.height / (2.0 * math.tan(camera.fov_y / 2.0))
            fx, cx, cy = fy, (camera.width - 1) / 2.0, (camera.height - 1) / 2.0
        return replace(camera, width=w, height=h, intrinsics=(fx, fy, cx + m, cy + m))
    except ValueError as e:
        raise ValueError(f"a guard band of {m} px does not fit this camera ({e}): lower settings.guard_band") from None


_BOX_FACES = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))


def _clip_polygon(poly: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """The part of the convex polygon `poly` (n, 4 homogeneous points) where plane @ v >= 0."""
    d = poly @ plane
    out = []
    for i in range(len(poly)):
        j = (i + 1) % len(poly)
        if d[i] >= 0:
            out.append(poly[i])
        if (d[i] >= 0) != (d[j] >= 0):
            out.append(poly[i] + (poly[j] - poly[i]) * (d[i] / (d[i] - d[j])))
    return np.array(out, np.float64).reshape(-1, 4)


def nearest_visible_depth(bounds, camera: Camera) -> float | None:
    """The smallest view depth -z (>= near) of the box (2, 3) inside the camera's view
    volume, or None when the box lies outside it.  Exact: the box clipped to the volume
    is convex, so its nearest point is a vertex, and each vertex is a corner of a box
    face clipped to the volume or a corner of the volume inside the box
    (tests/cpu/test_guard_band.py::test_nearest_visible_depth_is_exact)."""
    lo, hi = np.asarray(bounds, np.float64)
    corners = np.array(
        [[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    v = camera.view_np()
    view = np.concatenate([corners @ v[:3, :3].T + v[:3, 3], np.ones((8, 1))], 1)
    m, n, f = camera.exact_projection().matrix(), camera.near, camera.far
    planes = [m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], np.array([0, 0, -1.0, -n]), np.array([0, 0, 1.0, f])]
    pts = []
    for face in _BOX_FACES:
        poly = view[list(face)]
        for pl in planes:
            poly = _clip_polygon(poly, pl)
        pts.append(poly[:, 2])
    s, t = np.meshgrid([-1.0, 1.0], [-1.0, 1.0])
    for depth in (n, f):
        o, d = camera.exact_projection().view_rays(s.ravel(), t.ravel())
        p = o + d * depth  # the volume's corners at this depth, view space
        world = (p - v[:3, 3]) @ v[:3, :3]  # the view matrix is a rigid motion
        inside = np.all((world >= lo) & (world <= hi), axis=1)
        pts.append(-np.full(int(inside.sum()), depth))
    z = np.concatenate(pts)
    return float(max(np.min(-z), n)) if len(z) else None
