"""Ground-truth ambient occlusion by ray tracing (Embree, through embreex).

This module is the project's reference: it traces the same pinhole camera as
:mod:`hbao_wgpu.camera` (rays through pixel centres, clipped to [near, far]
like the rasterizer) and estimates ambient occlusion at each primary hit by
Monte Carlo over the hemisphere about the geometric face normal.

Three estimands (docs/validation.md, "What the ground truth estimates"):

``'uniform'``
    Directions uniform in solid angle over the hemisphere,
    ``AO = 1 - E[W(t)]`` with ``W(t) = 1 - t^2 / R^2`` for a first hit at
    distance ``t < R`` and 0 otherwise (``attenuation=False``: ``W = 1``
    inside R).  This is what HBAO with its attenuation approximates.
``'cosine'``
    Cosine-weighted directions (Malley's method: uniform points on the unit
    disk lifted to the hemisphere), ``AO = 1 - P(first hit within R)``: the
    visibility a ray tracer gives for a white diffuse surface (hard radius
    by default; ``attenuation=True`` applies W here too).
``'cosine_curved'``
    What GTAO with its falloff estimates: cosine-weighted directions as for
    ``'cosine'``, each scored 0/1 by whether a *curved* ray is blocked.  The
    ray from p in direction w, with ``u = w . v`` (v: unit vector to the eye)
    and ``low`` the cosine to v of the tangent plane in the plane of v and w,
    runs through the points at distance r from p whose angle theta to v has
    ``cos(theta) = low + (u - low) / W(r)``: it leaves p along w and bends
    towards the eye as W falls, meeting the eye's ray at
    ``r = R sqrt((1 - u) / (1 - low))``.  GTAO blends each sample's horizon
    cosine c towards low by its W, so it counts w occluded iff some point at r
    has ``low + W(r) (c - low) > u``, i.e. lies between this curve and the
    eye's ray.  View-dependent (through v); ``attenuation=False`` (the default
    is True) or R = inf make the curve the straight ray of length R, and the
    result is ``'cosine'``'s bit for bit.  Traced as :data:`CURVE_SEGMENTS`
    straight segments.

AO is 1 for an unoccluded point and 1 on background pixels.

embreex is an optional dependency (the ``reference`` extra); it is imported
only when a function here needs it.

Sampling (:mod:`hbao_wgpu.validation.sampling`): each pixel uses the same
``samples``-point Hammersley set on the unit square (u1 -> polar angle,
u2 -> azimuth), shifted by a per-pixel uniform
random offset modulo 1 (Cranley-Patterson rotation; the shift of u2 is a
random rotation about the normal).  Each pixel's estimate is therefore
unbiased and stratified; the reported ``stderr`` is the i.i.d. formula
``std(W, ddof=1) / sqrt(samples)``, which for this stratified set
over-estimates the real error (on the closed-form scenes the rms error is
about a quarter of it).  It is 0 where all samples agree, so it under-states
the error of rare occlusion (probability below ~1/samples); the bound
``0.5 / sqrt(samples)`` always holds.

Error rule: W takes values in [0, 1], so its variance is at most 1/4 and the
standard error of a mean of n samples is at most ``0.5 / sqrt(n)``
(:func:`stderr_bound`); the default 256 samples bound it by 0.031.
:func:`samples_for_stderr` inverts the rule.

Work is split into blocks of pixels run on a thread pool (embreex releases
the GIL), one thread per usable core.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from tqdm.auto import tqdm

from ..camera import Camera
from ..checks import boolean, choice, integer, number
from .sampling import (
    ESTIMANDS,
    OFFSET_REL,
    check_radius,
    hammersley,
    hemisphere_directions,
    offset_origins,
    orthonormal_basis,
    polar_map,
    resolve_attenuation,
    to_world,
)

__all__ = [
    "ESTIMANDS",
    "CURVED",
    "TRACE_ESTIMANDS",
    "CURVE_SEGMENTS",
    "RayScene",
    "trace_gbuffer",
    "trace_ao",
    "stderr_bound",
    "samples_for_stderr",
    "hemisphere_directions",
    "orthonormal_basis",
    "DEFAULT_SAMPLES",
]

_INSTALL_HINT = (
    "ground-truth ray tracing needs the optional dependency embreex: pip install '.[reference]' in the clone "
    "(or pip install embreex)"
)

#: Default AO samples per pixel: stderr_bound(256) = 0.03125.
DEFAULT_SAMPLES = 256

#: The estimand GTAO with its falloff estimates (docs/validation.md, "What GTAO with
#: attenuation estimates"): cosine-weighted visibility along curved rays.
CURVED = "cosine_curved"
#: What :func:`trace_ao` estimates: the two :data:`ESTIMANDS` and :data:`CURVED`.
TRACE_ESTIMANDS = (*ESTIMANDS, CURVED)
#: Straight segments a curved ray is traced as: against 128 the mean AO moves by < 1e-4
#: and a pixel by at most one ray in 128 (test_gtao_estimand.py::test_curve_segments_converge).
CURVE_SEGMENTS = 16

# embreex reports a miss as the initial tfar, 1e37 when none is given.
_MISS_T = 1e36
# Smallest batch worth splitting across threads.
_MIN_RAYS_PER_THREAD = 8192
# Largest batch of primary rays (each needs ~250 bytes of temporaries; they
# are few, so small batches cost nothing).
_PRIMARY_BATCH = 1 << 18


def _embreex():
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(_INSTALL_HINT) from exc
    return rtcore_scene, TriangleMesh


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------
# error rule


def stderr_bound(samples) -> float:
    """Upper bound on the per-pixel Monte Carlo standard error.

    Each sample's weight W lies in [0, 1], so Var(W) <= 1/4 and the standard
    error of the mean of ``samples`` samples is at most
    ``0.5 / sqrt(samples)`` (AO units, 0..1).  64 -> 0.0625, 256 -> 0.03125,
    1024 -> 0.0156.
    """
    n = integer("samples", samples, lo=1)
    return 0.5 / math.sqrt(n)


def samples_for_stderr(target: float) -> int:
    """Fewest samples per pixel whose :func:`stderr_bound` is <= ``target``.

    ``target`` is a standard error in AO units, in (0, 0.5].
    ``samples_for_stderr(0.03125) == 256``.
    """
    target = number("target", target, hi=0.5)
    if not target > 0.0:
        raise ValueError(f"target must be in (0, 0.5], got {target!r}")
    n = math.ceil((0.5 / target) ** 2 - 1e-9)
    return max(1, n)


# --------------------------------------------------------------------------
# scene


class RayScene:
    """A triangle mesh committed to Embree, reusable across calls.

    mesh: a ``trimesh.Trimesh`` (or anything with ``vertices`` (V, 3) and
    ``faces`` (F, 3)) in world units.  Embree stores vertices as float32.
    threads: worker threads for ray queries (default: the usable CPU cores).

    Attributes: ``face_normals`` (F, 3) float64 unit geometric normals
    (right-hand rule on the face's vertex order; zero for degenerate faces),
    ``n_faces``, ``threads``.
    """

    def __init__(self, mesh, threads: int | None = None):
        rtcs, TriangleMesh = _embreex()
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"mesh vertices must be (V, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
            raise ValueError(f"mesh faces must be (F, 3) with F >= 1, got {faces.shape}")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("mesh vertices must be finite")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError("mesh faces index outside the vertex array")
        if len(vertices) >= 2**31 or len(faces) >= 2**31:
            raise ValueError("mesh too large for Embree's 32-bit indices")
        faces = faces.astype(np.int32)
        self.threads = _cpu_count() if threads is None else integer("threads", threads, lo=1)
        # Robust traversal: no rays slip through the shared edges of large,
        # coarse triangles (the ground planes of the closed-form scenes).
        self._scene = rtcs.EmbreeScene(robust=True)
        self._geometry = TriangleMesh(self._scene, vertices.astype(np.float32), faces)
        v0 = vertices[faces[:, 0]]
        normals = np.cross(vertices[faces[:, 1]] - v0, vertices[faces[:, 2]] - v0)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        np.divide(normals, length, out=normals, where=length > 0)  # degenerate: stays 0
        self.face_normals = normals
        self.n_faces = len(faces)
        # Embree builds its BVH on the first query; do it here, single-threaded,
        # so that later concurrent queries only read the scene.
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0.0, 0.0, 1.0]], np.float32), query="DISTANCE")

    # Each query takes float32 C-contiguous (M, 3) origins and directions and
    # splits the batch across threads; rays are independent, so the results do
    # not depend on the split.
    def _run(self, origins, directions, tfar, query, pool):
        m = len(origins)
        parts = 1 if pool is None else min(self.threads, max(1, m // _MIN_RAYS_PER_THREAD))
        tfar_is_array = isinstance(tfar, np.ndarray)

        def one(sl):
            d = tfar[sl] if tfar_is_array else tfar
            return self._scene.run(
                origins[sl], directions[sl], dists=d, query=query, output=1 if query == "INTERSECT" else None
            )

        if parts == 1:
            return one(slice(0, m))
        edges = np.linspace(0, m, parts + 1).astype(int)
        results = list(pool.map(one, [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=False)]))
        if query == "INTERSECT":
            return {k: np.concatenate([r[k] for r in results]) for k in ("primID", "tfar")}
        return np.concatenate(results)

    def first_hit(self, origins, directions, tfar=None, pool=None):
        """Closest hits: returns (t (M,) float32, face (M,) int32, -1 on a miss)."""
        out = self._run(origins, directions, tfar, "INTERSECT", pool)
        return out["tfar"], out["primID"]

    def distance(self, origins, directions, tfar=None, pool=None):
        """First-hit distances (M,) float32; a miss returns tfar (1e37 if None)."""
        return self._run(origins, directions, tfar, "DISTANCE", pool)

    def occluded(self, origins, directions, tfar=None, pool=None):
        """(M,) bool: something lies along the ray before tfar."""
        return self._run(origins, directions, tfar, "OCCLUDED", pool) != -1


def _as_scene(mesh) -> RayScene:
    return mesh if isinstance(mesh, RayScene) else RayScene(mesh)


# --------------------------------------------------------------------------
# primary rays


def trace_gbuffer(mesh, camera: Camera, chunk_rays: int = 2_000_000) -> dict:
    """Ray-traced G-buffer: primary hits through pixel centres.

    mesh: ``trimesh.Trimesh`` in world units (or a :class:`RayScene`).
    camera: :class:`~hbao_wgpu.camera.Camera`; hits are kept only between its
    near and far planes (view depth ``-z_view`` in [near, far]), as the
    rasterizer clips.
    chunk_rays: at most this many primary rays are traced per batch
    (bounds temporary memory; batches are also capped at 262144 rays).
    Memory: ~130 bytes a pixel for the outputs, plus the camera's float64
    pixel rays.

    Returns a dict of (H, W) images, H = camera.height, W = camera.width,
    row 0 at the top:

    ``position_view``  (H, W, 3) float32, view space (OpenGL: camera looks
                       down -z), NaN on background;
    ``normal_view``    (H, W, 3) float32 unit geometric face normal, flipped
                       to face the camera, view space; zeros on background;
    ``hit``            (H, W) bool;
    ``depth_view``     (H, W) float32 view depth ``-z_view`` (world units,
                       > 0), NaN on background;
    ``position_world`` (H, W, 3) float64, NaN on background;
    ``normal_world``   (H, W, 3) float64, zeros on background;
    ``face_index``     (H, W) int32 hit triangle, -1 on background.
    """
    scene = _as_scene(mesh)
    chunk_rays = integer("chunk_rays", chunk_rays, lo=1)
    H, W = camera.height, camera.width
    origins, dirs = camera.pixel_rays()  # the eye, or one origin a pixel (orthographic: parallel rays)
    dirs = dirs.reshape(-1, 3)
    origins = origins.reshape(-1, 3) if origins.ndim > 1 else origins
    view = camera.view_np()
    rot, trans = view[:3, :3], view[:3, 3]
    n = H * W
    face = np.full(n, -1, dtype=np.int32)
    pos_w = np.full((n, 3), np.nan)
    nrm_w = np.zeros((n, 3))
    pos_v = np.full((n, 3), np.nan, dtype=np.float32)
    nrm_v = np.zeros((n, 3), dtype=np.float32)
    step = min(chunk_rays, _PRIMARY_BATCH)
    with ThreadPoolExecutor(scene.threads) as pool:
        for a in range(0, n, step):
            org = origins[a : a + step] if origins.ndim > 1 else origins
            ok, fh, p, fn = _primary_hits(scene, camera, org, dirs[a : a + step], pool)
            rows = a + ok
            face[rows], pos_w[rows], nrm_w[rows] = fh, p, fn
            pos_v[rows] = p @ rot.T + trans
            nrm_v[rows] = fn @ rot.T
    return {
        "position_view": pos_v.reshape(H, W, 3),
        "normal_view": nrm_v.reshape(H, W, 3),
        "hit": (face >= 0).reshape(H, W),
        "depth_view": (-pos_v[:, 2]).reshape(H, W),
        "position_world": pos_w.reshape(H, W, 3),
        "normal_world": nrm_w.reshape(H, W, 3),
        "face_index": face.reshape(H, W),
    }


def _primary_hits(scene, camera, eye, d, pool):
    """Closest hits of the rays eye + t d (d: (M, 3) float64; eye (3,) or one origin per
    ray, (M, 3), on the plane through the eye) between the camera's near and far planes:
    (indices into d of the hits, their faces, world points, face normals flipped to face
    the camera)."""
    # Start each ray on the near plane and stop it at the far plane.
    cos_fwd = d @ -camera.view_np()[2, :3]  # world-space viewing direction (view -z)
    t_near = camera.near / cos_fwd
    org = np.ascontiguousarray(eye + t_near[:, None] * d, dtype=np.float32)
    seg = (camera.far / cos_fwd - t_near).astype(np.float32)
    th, fh = scene.first_hit(org, np.ascontiguousarray(d, dtype=np.float32), seg, pool)
    del org, seg
    ok = np.flatnonzero(fh >= 0)
    dh = d[ok]
    p = (eye[ok] if eye.ndim > 1 else eye) + (t_near[ok] + th[ok])[:, None] * dh
    fn = scene.face_normals[fh[ok]]
    fn[np.einsum("ij,ij->i", fn, dh) > 0.0] *= -1.0  # face the camera
    return ok, fh[ok], p, fn


# --------------------------------------------------------------------------
# ambient occlusion


def trace_ao(
    mesh,
    camera: Camera,
    radius: float,
    samples: int = DEFAULT_SAMPLES,
    estimand: str = "uniform",
    seed: int = 0,
    chunk_rays: int = 2_000_000,
    progress: bool = False,
    attenuation: bool | None = None,
    offset: float | None = None,
    offset_rel: float = OFFSET_REL,
    curve_segments: int = CURVE_SEGMENTS,
) -> dict:
    """Ground-truth AO per pixel by Monte Carlo ray tracing.

    mesh: ``trimesh.Trimesh`` in world units, or a :class:`RayScene` to reuse
    one scene across calls (building one for 1.3 M triangles takes ~3 s).
    camera: the :class:`~hbao_wgpu.camera.Camera` (its width x height is the image size).
    radius: R, the maximum occluder distance in world units (> 0; ``inf``: every hit counts with W = 1).
    samples: hemisphere rays per pixel (>= 2 for a standard error; :func:`stderr_bound`).
    estimand: ``'uniform'`` (solid angle, HBAO's), ``'cosine'`` (a diffuse ray tracer's) or
    ``'cosine_curved'`` (GTAO's with attenuation: cosine-weighted, curved rays; module docstring).
    seed: seed of the per-pixel random rotations (same seed, same result).
    chunk_rays: AO rays traced per batch; temporary memory is about ``70 * chunk_rays``
    bytes (``250 * chunk_rays`` for curved rays) on top of the per-pixel images, whatever
    the image size and sample count.
    progress: show a tqdm bar over batches.
    attenuation: weight hits by ``W(t) = 1 - t^2/R^2`` (True) or count every hit
    within R (False).  Default: True for 'uniform' and 'cosine_curved', False for 'cosine'.
    offset: ray origins are moved this far (world units) along the normal off the
    surface; None: ``offset_rel * max(|p|_inf, |p - eye|)`` per pixel
    (:func:`hbao_wgpu.validation.sampling.offset_origins`, ~6e-4 for the closed-form scenes).
    curve_segments: straight segments per curved ray ('cosine_curved' only, >= 1).

    Returns a dict:
    ``ao``      (H, W) float32 AO in [0, 1], 1 = unoccluded, 1 on background;
    ``stderr``  (H, W) float32 per-pixel standard error (i.i.d. formula, see the
                module docstring; 0 on background; NaN if samples == 1);
    ``hit``     (H, W) bool, primary hit;
    ``time_s``  float, wall time of the whole call;
    ``rays``    int, AO rays cast (hit pixels x samples);
    ``rays_per_s`` float, AO rays per second of the AO stage (primary rays excluded);
    ``gbuffer`` the :func:`trace_gbuffer` dict the AO was computed on;
    plus the settings ``radius``, ``samples``, ``estimand``, ``attenuation``.
    """
    t_start = time.perf_counter()
    radius, samples, attenuation = _check_ao_args(radius, samples, estimand, attenuation, offset, offset_rel)
    chunk_rays = integer("chunk_rays", chunk_rays, lo=1)
    curve_segments = integer("curve_segments", curve_segments, lo=1)
    scene = _as_scene(mesh)
    gb = trace_gbuffer(scene, camera, chunk_rays=chunk_rays)
    idx = np.flatnonzero(gb["hit"].reshape(-1))
    origins, normals = _ao_origins(gb, idx, camera.eye, offset, offset_rel)
    job = _make_job(scene, camera, idx, origins, normals, samples, estimand, radius, attenuation, seed, curve_segments)
    t_ao = time.perf_counter()
    sum_w, sum_w2 = _accumulate(job, _blocks(len(idx), samples, chunk_rays, scene.threads), progress)
    t_ao = time.perf_counter() - t_ao
    ao, stderr = _ao_images(sum_w, sum_w2, samples, idx, gb["hit"].shape)
    rays = len(idx) * samples
    out = {"ao": ao, "stderr": stderr, "hit": gb["hit"], "time_s": time.perf_counter() - t_start, "rays": rays}
    out["rays_per_s"] = rays / t_ao if t_ao > 0 else float("nan")
    out.update(gbuffer=gb, radius=radius, samples=samples, estimand=estimand, attenuation=attenuation)
    return out


def _check_ao_args(radius, samples, estimand, attenuation, offset, offset_rel) -> tuple[float, int, bool]:
    """trace_ao's argument checks: (radius, samples, attenuation) normalised."""
    radius = check_radius(radius)
    samples = integer("samples", samples, lo=1)
    choice("estimand", estimand, TRACE_ESTIMANDS)
    if estimand == CURVED:
        attenuation = True if attenuation is None else boolean("attenuation", attenuation)
    else:
        attenuation = resolve_attenuation(estimand, attenuation)
    if offset is not None:
        number("offset", offset, lo=0.0, unit="world units")
    number("offset_rel", offset_rel, lo=0.0)
    return radius, samples, attenuation


def _ao_origins(gb, idx, eye, offset, offset_rel) -> tuple[np.ndarray, np.ndarray]:
    """(origins, normals), (len(idx), 3) float32, of the AO rays of the hit pixels idx;
    float64 temporaries are kept small by working in batches."""
    origins = np.empty((len(idx), 3), dtype=np.float32)
    normals = np.empty((len(idx), 3), dtype=np.float32)
    pos, nrm = gb["position_world"].reshape(-1, 3), gb["normal_world"].reshape(-1, 3)
    for a in range(0, len(idx), _PRIMARY_BATCH):
        sel = idx[a : a + _PRIMARY_BATCH]
        origins[a : a + len(sel)] = offset_origins(pos[sel], nrm[sel], eye, offset, offset_rel)
        normals[a : a + len(sel)] = nrm[sel]
    return origins, normals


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
    """The curved rays of estimand 'cosine_curved' (module docstring): the directions of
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


def _make_job(scene, camera, idx, origins, normals, samples, estimand, radius, attenuation, seed, segments) -> _AoJob:
    """trace_ao's job: curved rays for 'cosine_curved' with a falloff, which needs the
    unit vector from each hit pixel's point to the eye (minus its primary ray's
    direction); without one (no attenuation, R = inf) the curve is the straight ray
    and 'cosine' with a hard radius is the same job."""
    if estimand != CURVED:
        return _AoJob(scene, origins, normals, samples, estimand, radius, attenuation, seed)
    if not attenuation or not math.isfinite(radius):
        return _AoJob(scene, origins, normals, samples, "cosine", radius, False, seed)
    _, dirs = camera.pixel_rays()
    views = np.ascontiguousarray(-dirs.reshape(-1, 3)[idx], dtype=np.float32)
    return _CurvedJob(scene, origins, normals, views, samples, radius, seed, segments)


def _blocks(n_pix, samples, chunk_rays, threads) -> list[tuple[int, int, int, int]]:
    """(p0, p1, s0, s1) blocks of pixels x samples.  Each holds at most chunk_rays /
    threads rays and at most `threads` run at once, so at most chunk_rays rays are in
    memory (test_reference.py::test_chunk_rays_bounds_memory)."""
    task_rays = max(1, chunk_rays // threads)
    pix_block = max(1, task_rays // samples)
    smp_block = min(samples, task_rays)
    return [
        (p0, min(n_pix, p0 + pix_block), s0, min(samples, s0 + smp_block))
        for p0 in range(0, n_pix, pix_block)
        for s0 in range(0, samples, smp_block)
    ]


def _accumulate(job: _AoJob, blocks, progress: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per hit pixel, the sums of W and W^2 over all blocks, traced on the scene's threads."""
    sum_w = np.zeros(len(job.origins))
    sum_w2 = np.zeros(len(job.origins))
    threads = job.scene.threads
    with tqdm(total=len(blocks), desc="trace_ao", unit="chunk", disable=not progress) as bar:
        with ThreadPoolExecutor(threads) as pool:
            for (p0, p1, _, _), (s_w, s_w2) in zip(blocks, pool.map(lambda b: job.sums(*b), blocks), strict=True):
                sum_w[p0:p1] += s_w
                sum_w2[p0:p1] += s_w2
                bar.update(1)
    return sum_w, sum_w2


def _ao_images(sum_w, sum_w2, samples, idx, shape) -> tuple[np.ndarray, np.ndarray]:
    """(AO, stderr) images, float32 of `shape`, from the per-hit-pixel sums of W and W^2:
    AO = 1 - mean(W) (1 on background), stderr = std(W, ddof=1) / sqrt(samples) (0 on
    background, NaN for one sample)."""
    mean = sum_w / samples
    if samples == 1:
        err = np.full(len(mean), np.nan)
    else:
        err = np.sqrt(np.maximum(sum_w2 - samples * mean * mean, 0.0) / (samples - 1) / samples)
    ao = np.ones(shape, dtype=np.float32).reshape(-1)
    ao[idx] = 1.0 - mean
    stderr = np.zeros(shape, dtype=np.float32).reshape(-1)
    stderr[idx] = err
    return ao.reshape(shape), stderr.reshape(shape)
