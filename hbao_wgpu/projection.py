"""`Projection`: an OpenGL projection matrix (perspective or orthographic) as the
entries the compute passes need, validated to what float32 holds.
`Camera.exact_projection` and `Projection.from_camera` build one from a camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import checks

F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).tiny)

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
    def from_camera(camera) -> Projection:
        """From a `Camera`'s float32 OpenGL matrix (`Camera.proj_gl`); untyped, so this
        module need not import hbao_wgpu/camera.py, which imports it."""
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
