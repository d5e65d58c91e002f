"""The GPU constants block (struct Params in wgsl/common.wgsl), filled in one place.

`Projection` is the part of a projection matrix the passes need; it comes from
a `Camera` or from a user's own OpenGL-style 4x4 matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .settings import Settings

# Field order and names must match `struct Params` in wgsl/common.wgsl
# (all f32, so the WGSL layout is the packed one); a test checks it.
PARAMS_FIELDS = (
    "width",
    "height",
    "inv_p00",
    "inv_p11",
    "p22",
    "p23",
    "radius",
    "inv_r2",
    "max_radius_px",
    "proj_scale",
    "bias",
    "sin_bias",
    "strength",
    "sharpness",
    "pad0",
    "pad1",
)
PARAMS_DTYPE = np.dtype([(name, "<f4") for name in PARAMS_FIELDS])

# The DEPTH_ENCODING override constant of the shaders, per Settings.depth_encoding.
DEPTH_CODE = {"ogl": 0, "linear": 1}


@dataclass(frozen=True)
class Projection:
    """A symmetric perspective projection, OpenGL conventions (glm.perspective).

    p00 = 1 / (tan(fov/2) * aspect), p11 = 1 / tan(fov/2), p22 = -(f+n)/(f-n),
    p23 = -2 f n / (f-n) (row-major maths indices, 0-based).
    """

    p00: float
    p11: float
    p22: float
    p23: float

    @staticmethod
    def from_camera(camera) -> Projection:
        return Projection.from_matrix(np.array(camera.proj_gl(), dtype=np.float64))

    @staticmethod
    def from_matrix(m) -> Projection:
        """From a (4, 4) OpenGL-style perspective matrix in row-major maths layout
        (the matrix M with clip = M @ [x, y, z, 1])."""
        m = np.asarray(m, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"projection must be a finite (4, 4) matrix, got shape {m.shape}")
        expect_zero = [(0, 1), (0, 2), (0, 3), (1, 0), (1, 2), (1, 3), (2, 0), (2, 1), (3, 0), (3, 1), (3, 3)]
        if any(abs(m[i, j]) > 1e-6 * max(1.0, abs(m[0, 0])) for i, j in expect_zero) or abs(m[3, 2] + 1) > 1e-6:
            raise ValueError(
                "projection must be a symmetric OpenGL perspective matrix (glm.perspective "
                "layout: only [0,0], [1,1], [2,2], [2,3] free and [3,2] = -1); "
                "off-centre or orthographic projections are not supported"
            )
        if not (m[0, 0] > 0 and m[1, 1] > 0):
            raise ValueError("projection [0,0] and [1,1] must be > 0")
        if not m[2, 2] < -1.0:
            # -(f+n)/(f-n) rounds to -1 in float32 once far/near > ~3.4e7 (or a bad matrix):
            # far would be 1/0 (a FloatingPointError, not a message, under np.seterr raise)
            raise ValueError(
                f"projection [2,2] = {m[2, 2]!r} must be < -1: far/near is too large for a "
                "float32 projection (keep far/near below about 1e7)"
            )
        near = m[2, 3] / (m[2, 2] - 1.0)
        far = m[2, 3] / (m[2, 2] + 1.0)
        if not (near > 0 and far > near):
            raise ValueError(f"projection encodes near={near:g}, far={far:g}; need 0 < near < far")
        return Projection(float(m[0, 0]), float(m[1, 1]), float(m[2, 2]), float(m[2, 3]))


def gpu_constants(settings: Settings, proj: Projection, width: int, height: int) -> np.ndarray:
    """The Params record (one element of PARAMS_DTYPE) for these settings and view."""
    p = np.zeros((), dtype=PARAMS_DTYPE)
    bias = math.radians(settings.bias_deg)
    p["width"], p["height"] = width, height
    p["inv_p00"], p["inv_p11"] = 1.0 / proj.p00, 1.0 / proj.p11
    p["p22"], p["p23"] = proj.p22, proj.p23
    p["radius"] = settings.radius
    p["inv_r2"] = 1.0 / (settings.radius * settings.radius)
    p["max_radius_px"] = settings.max_radius_px
    p["proj_scale"] = proj.p11 * height / 2.0
    p["bias"], p["sin_bias"] = bias, math.sin(bias)
    p["strength"] = settings.strength
    p["sharpness"] = settings.blur_sharpness / settings.radius
    return p


def hbao_constants(settings: Settings, noise_size: int) -> dict:
    """The `override` constants of wgsl/hbao.wgsl (the specialisation key)."""
    return {
        "DIRECTIONS": settings.directions,
        "STEPS": settings.steps,
        "ROTATE": int(settings.rotate and settings.noise != "none"),
        "JITTER": int(settings.jitter and settings.noise != "none"),
        "SNAP": int(settings.snap),
        "ATTENUATION": int(settings.attenuation),
        "ESTIMATOR": {"hbao": 0, "gtao": 1}[settings.estimator],
        "NOISE_SIZE": noise_size,
        "DEPTH_ENCODING": DEPTH_CODE[settings.depth_encoding],
    }


def binomial5() -> np.ndarray:
    """The seed's n = 5 Gaussian kernel: binomial [1, 4, 6, 4, 1] / 16 (variance exactly 1),
    as half-weights w[0..2]."""
    return np.array([6, 4, 1], dtype=np.float64) / 16.0


def gaussian_half(sigma: float) -> np.ndarray:
    """Sampled Gaussian of standard deviation sigma (pixels), half-width ceil(3 sigma),
    as half-weights w[0..r] (the shader renormalises over valid taps)."""
    r = int(math.ceil(3.0 * sigma))
    i = np.arange(r + 1)
    return np.exp(-(i * i) / (2.0 * sigma * sigma))


def blur_plan(settings: Settings) -> list[tuple[str, int, np.ndarray]]:
    """The blur dispatches for these settings: a list of (shader, axis, half-weights).

    k passes of the 5-tap kernel have variance k; the single wide kernel with
    sigma = sqrt(k) has the same (r = sqrt(sum r_i^2)); the bilateral blur uses
    that sigma too.
    """
    if not settings.blur_enabled:
        return []
    k = settings.blur_passes
    if settings.blur == "gaussian":
        w = binomial5()
        return [("blur", axis, w) for _ in range(k) for axis in (0, 1)]
    sigma = math.sqrt(k)
    w = gaussian_half(sigma)  # blur_passes <= 64 keeps the half-width <= 24 < 64 slots
    name = "blur" if settings.blur == "gaussian_wide" else "bilateral_blur"
    return [(name, 0, w), (name, 1, w)]
