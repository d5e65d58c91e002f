"""The ray tracer's AO rays and how each is scored, block by block: straight rays for
'uniform' and 'cosine' (:class:`_AoJob`), curved rays for 'cosine_curved'
(:class:`_CurvedJob`); the estimands are described in
:mod:`hbao_wgpu.validation.raytrace`, which runs these jobs.
"""

from __future__ import annotations

import math

import numpy as np

from .sampling import hammersley, orthonormal_basis, polar_map, to_world

# embreex reports a miss as the initial tfar, 1e37 when none is given.
_MISS_T = 1e36


class _AoJob:
    """The AO rays of all hit pixels, made and scored block by block.

    Per hit pixel: a Cranley-Patterson shift of u1 and a rotation about the normal (the
    same as shifting u2), drawn up front so that the result does not depend on how the
    work is split (test_reference.py::test_chunking_does_not_change_results)."""

    def __init__(self, scene, origins, normals, samples, estimand, radius, attenuation, seed):
        self.scene, self.origins, self.normals = scene, origins, normals
        self.estimand, self.attenuation = estimand, attenuation
        rng = np.random.default_rng(seed)
        self.shift = rng.random(len(origins), dtype=np.float32)
        angle = rng.random(len(origins)) * (2.0 * math.pi)
        self.rot_c = np.cos(angle).astype(np.float32)
        self.rot_s = np.sin(angle).astype(np.float32)
        h1, h2 = hammersley(0, samples, samples)
        self.h1 = h1.astype(np.float32)
        self.base_c = np.cos(2.0 * math.pi * h2).astype(np.float32)
        self.base_s = np.sin(2.0 * math.pi * h2).astype(np.float32)
        # A finite R stops the rays at R (float32, as Embree stores it); R = inf lets
        # them run to a miss, which embreex reports as a distance above _MISS_T.
        self.finite = math.isfinite(radius)
        self.r32 = np.float32(radius)
        self.tfar = float(self.r32) if self.finite else None
        self.limit = self.r32 if self.finite else np.float32(_MISS_T)

    def directions(self, p0, p1, s0, s1) -> np.ndarray:
        """World directions ((p1 - p0) * (s1 - s0), 3) float32 of samples s0..s1-1 of hit pixels p0..p1-1."""
        u1 = np.add.outer(self.shift[p0:p1], self.h1[s0:s1])
        np.subtract(u1, np.float32(1.0), out=u1, where=u1 >= 1.0)
        r, z = polar_map(u1, self.estimand)
        c, sn = self.rot_c[p0:p1, None], self.rot_s[p0:p1, None]
        x = r * (self.base_c[s0:s1] * c - self.base_s[s0:s1] * sn)
        y = r * (self.base_s[s0:s1] * c + self.base_c[s0:s1] * sn)
        del r
        nr = self.normals[p0:p1]
        tg, bt = orthonormal_basis(nr)
        return to_world(x, y, z, tg[:, None], bt[:, None], nr[:, None]).reshape(-1, 3)

    def sums(self, p0, p1, s0, s1) -> tuple[np.ndarray, np.ndarray]:
        """Sums of W and W^2 over samples s0..s1-1 of hit pixels p0..p1-1, float64."""
        d = self.directions(p0, p1, s0, s1)
        o = np.repeat(self.origins[p0:p1], s1 - s0, axis=0)
        shape = (p1 - p0, s1 - s0)
        if not self.attenuation:
            k = self.scene.occluded(o, d, self.tfar).reshape(shape).sum(axis=1).astype(np.float64)
            return k, k
        t = self.scene.distance(o, d, self.tfar).reshape(shape)
        del o, d
        inside = t < self.limit
        if self.finite:
            t /= self.r32
            w = np.where(inside, 1.0 - t * t, np.float32(0.0))
        else:
            w = inside.astype(np.float32)
        return w.sum(axis=1, dtype=np.float64), (w * w).sum(axis=1, dtype=np.float64)


class _CurvedJob(_AoJob):
    """The curved rays of estimand 'cosine_curved' (raytrace's docstring): the directions of
    'cosine', each traced as `segments` straight segments of its curve, 0/1 each.

    The curve's vertices sit at r_k = (s r_max + r_theta(s)) / 2 for s = k / segments:
    the mean of a step even in r and one even in the angle to v (r_theta), so that both
    the long nearly straight part of a grazing ray and its swing towards the eye near
    r = R are resolved (test_gtao_estimand.py::test_curve_segments_converge)."""

    def __init__(self, scene, origins, normals, views, samples, radius, seed, segments):
        super().__init__(scene, origins, normals, samples, "cosine", radius, True, seed)
        self.views, self.segments, self.radius = views, segments, np.float32(radius)

    def sums(self, p0, p1, s0, s1) -> tuple[np.ndarray, np.ndarray]:
        m = s1 - s0
        d = self.directions(p0, p1, s0, s1)
        v = np.repeat(self.views[p0:p1], m, axis=0)
        origin = np.repeat(self.origins[p0:p1], m, axis=0)
        side, *scalars = self.curve(d, v, np.repeat(self.normals[p0:p1], m, axis=0))
        # The rays not yet blocked, one column each: origin, v, side (rows 0-8), low,
        # rise, r_max, theta_u (9-12), so that dropping blocked rays is one gather.
        cols = np.concatenate([origin.T, v.T, side.T, np.stack(scalars)])
        ids = np.arange(len(d))
        start = origin
        blocked = np.zeros(len(d), bool)
        for k in range(1, self.segments + 1):
            end = self.vertex(k, cols)
            seg = end - start
            length = np.sqrt(np.einsum("ij,ij->i", seg, seg))
            seg /= np.maximum(length, np.float32(1e-30))[:, None]
            # a curve of length 0 (a ray along v) is never blocked
            hit = self.scene.occluded(start, seg, length) & (length > 0)
            blocked[ids[hit]] = True
            start = end
            if 4 * np.count_nonzero(hit) > len(hit):  # else the blocked rays ride along
                ids, cols, start = ids[~hit], cols[:, ~hit], end[~hit]
        k = blocked.reshape(p1 - p0, m).sum(axis=1).astype(np.float64)
        return k, k

    def curve(self, d, v, n) -> tuple[np.ndarray, ...]:
        """Per direction d (unit vectors v to the eye, normals n; (M, 3) each): the unit
        vector `side` in the plane of v and d, normal to v on d's side, ``low`` (the
        tangent plane's cosine to v there), ``rise = u - low``, the end ``r_max`` and
        d's angle ``theta_u`` to v; (M,) float32 each but side."""
        u = np.einsum("ij,ij->i", d, v)
        side = d - u[:, None] * v
        side /= np.maximum(np.sqrt(np.einsum("ij,ij->i", side, side)), np.float32(1e-20))[:, None]
        on, vn = np.einsum("ij,ij->i", side, n), np.einsum("ij,ij->i", v, n)
        low = -on / np.maximum(np.sqrt(on * on + vn * vn), np.float32(1e-20))
        rise = np.maximum(u - low, np.float32(0.0))  # u >= low on the hemisphere, up to rounding
        span = np.maximum(np.float32(1.0) - low, np.float32(1e-20))
        r_max = self.radius * np.sqrt(np.clip((np.float32(1.0) - u) / span, 0.0, 1.0))
        return side, low, rise, r_max, np.arccos(np.clip(u, -1.0, 1.0))

    def vertex(self, k, cols) -> np.ndarray:
        """Vertex k (1..segments) of the curves whose columns `cols` :meth:`sums` holds,
        (M, 3) float32."""
        o, v, side = cols[0:3], cols[3:6], cols[6:9]
        low, rise, r_max, theta_u = cols[9:13]
        one = np.float32(1.0)
        s = np.float32(k / self.segments)
        gap = np.maximum(np.cos(theta_u * (one - s)) - low, np.float32(1e-20))
        r_theta = self.radius * np.sqrt(np.clip(one - rise / gap, 0.0, 1.0))
        r = np.minimum(np.float32(0.5) * (s * r_max + r_theta), r_max)
        if k == self.segments:
            c = np.ones_like(r)  # the curve ends on the eye's ray
        else:
            w = np.maximum(one - (r / self.radius) ** 2, np.float32(1e-20))
            c = np.minimum(low + rise / w, one)
        sn = np.sqrt(np.maximum(one - c * c, np.float32(0.0)))
        return np.ascontiguousarray((o + r * (c * v + sn * side)).T, dtype=np.float32)
