"""Ground-truth ambient occlusion by ray tracing (Embree, through embreex).

This module is the project's reference: it traces the same pinhole camera as
:mod:`hbao_wgpu.camera` (rays through pixel centres, clipped to [near, far]
like the rasterizer) and estimates ambient occlusion at each primary hit by
Monte Carlo over the hemisphere about the geometric face normal.

Two estimands (see REFERENCE.md section 1, "What HBAO estimates"):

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

AO is 1 for an unoccluded point and 1 on background pixels.

embreex is an optional dependency (the ``reference`` extra); it is imported
only when a function here needs it.

Sampling: each pixel uses the same ``samples``-point Hammersley set on the unit
square (u1 -> polar angle, u2 -> azimuth), shifted by a per-pixel uniform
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

from ..camera import Camera

__all__ = [
    "ESTIMANDS",
    "RayScene",
    "trace_gbuffer",
    "trace_ao",
    "stderr_bound",
    "samples_for_stderr",
    "hemisphere_directions",
    "orthonormal_basis",
    "DEFAULT_SAMPLES",
]

_INSTALL_HINT = "ground-truth ray tracing needs the optional dependency embreex: pip install hbao-wgpu[reference]"

#: Default AO samples per pixel: stderr_bound(256) = 0.03125.
DEFAULT_SAMPLES = 256

# embreex reports a miss as the initial tfar, 1e37 when none is given.
_MISS_T = 1e36
# Smallest batch worth splitting across threads.
_MIN_RAYS_PER_THREAD = 8192
# Largest batch of primary rays (each needs ~250 bytes of temporaries; they
# are few, so small batches cost nothing).
_PRIMARY_BATCH = 1 << 18

ESTIMANDS = ("uniform", "cosine")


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
    n = _positive_int("samples", samples)
    return 0.5 / math.sqrt(n)


def samples_for_stderr(target: float) -> int:
    """Fewest samples per pixel whose :func:`stderr_bound` is <= ``target``.

    ``target`` is a standard error in AO units, in (0, 0.5].
    ``samples_for_stderr(0.03125) == 256``.
    """
    target = float(target)
    if not 0.0 < target <= 0.5 or not math.isfinite(target):
        raise ValueError(f"target must be in (0, 0.5], got {target!r}")
    n = math.ceil((0.5 / target) ** 2 - 1e-9)
    return max(1, n)


# --------------------------------------------------------------------------
# hemisphere sampling


def orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t, b) with (t, b, n) right-handed and orthonormal.

    n: (..., 3) unit vectors.  Returns two (..., 3) arrays of n's dtype.
    Branch-free construction of Duff et al., "Building an Orthonormal Basis,
    Revisited" (JCGT 2017).
    """
    n = np.asarray(n)
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    sign = np.where(nz >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + nz)
    b = nx * ny * a
    t = np.stack([1.0 + sign * nx * nx * a, sign * b, -sign * nx], axis=-1)
    bt = np.stack([b, sign + ny * ny * a, -ny], axis=-1)
    return t.astype(n.dtype, copy=False), bt.astype(n.dtype, copy=False)


def hemisphere_directions(u1, u2, estimand: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map points of the unit square to local hemisphere directions.

    u1, u2: arrays of the same shape, values in [0, 1).
    estimand: ``'uniform'`` (uniform in solid angle: cos(theta) = u1) or
    ``'cosine'`` (Malley: disk radius sqrt(u1), cos(theta) = sqrt(1 - u1)).
    Returns (x, y, z) with z along the normal (z >= 0), unit length.
    """
    u1 = np.asarray(u1)
    u2 = np.asarray(u2)
    phi = (2.0 * math.pi) * u2
    if estimand == "uniform":
        z = u1
        r = np.sqrt(np.maximum(1.0 - u1 * u1, 0.0))
    elif estimand == "cosine":
        r = np.sqrt(u1)
        z = np.sqrt(np.maximum(1.0 - u1, 0.0))
    else:
        raise ValueError(f"estimand must be one of {ESTIMANDS}, got {estimand!r}")
    return r * np.cos(phi), r * np.sin(phi), z


def _radical_inverse_base2(k: np.ndarray) -> np.ndarray:
    """Van der Corput radical inverse of non-negative integers k (< 2^32)."""
    v = np.asarray(k, dtype=np.uint64) & np.uint64(0xFFFFFFFF)
    v = ((v >> np.uint64(1)) & np.uint64(0x55555555)) | ((v & np.uint64(0x55555555)) << np.uint64(1))
    v = ((v >> np.uint64(2)) & np.uint64(0x33333333)) | ((v & np.uint64(0x33333333)) << np.uint64(2))
    v = ((v >> np.uint64(4)) & np.uint64(0x0F0F0F0F)) | ((v & np.uint64(0x0F0F0F0F)) << np.uint64(4))
    v = ((v >> np.uint64(8)) & np.uint64(0x00FF00FF)) | ((v & np.uint64(0x00FF00FF)) << np.uint64(8))
    v = ((v >> np.uint64(16)) & np.uint64(0x0000FFFF)) | ((v & np.uint64(0x0000FFFF)) << np.uint64(16))
    return v.astype(np.float64) * (1.0 / 4294967296.0)


def _hammersley(k0: int, k1: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points k0..k1-1 of the n-point Hammersley set, each (k1 - k0,) float64."""
    k = np.arange(k0, k1)
    return (k + 0.5) / n, _radical_inverse_base2(k)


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
        self.threads = _cpu_count() if threads is None else _positive_int("threads", threads)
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


def _positive_int(name, v) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def _progress(total, enabled, desc):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit="chunk")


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
    chunk_rays = _positive_int("chunk_rays", chunk_rays)
    H, W = camera.height, camera.width
    eye, dirs = camera.pixel_rays()
    dirs = dirs.reshape(-1, 3)
    view = camera.view_np()
    rot, trans = view[:3, :3], view[:3, 3]
    forward = -view[2, :3]  # world-space viewing direction (view -z)

    n = H * W
    face = np.full(n, -1, dtype=np.int32)
    pos_w = np.full((n, 3), np.nan)
    nrm_w = np.zeros((n, 3))
    pos_v = np.full((n, 3), np.nan, dtype=np.float32)
    nrm_v = np.zeros((n, 3), dtype=np.float32)
    step = min(chunk_rays, _PRIMARY_BATCH)
    with ThreadPoolExecutor(scene.threads) as pool:
        for a in range(0, n, step):
            b = min(n, a + step)
            d = dirs[a:b]
            # Start each ray on the near plane and stop it at the far plane.
            cos_fwd = d @ forward
            t_near = camera.near / cos_fwd
            org = np.ascontiguousarray(eye + t_near[:, None] * d, dtype=np.float32)
            seg = (camera.far / cos_fwd - t_near).astype(np.float32)
            th, fh = scene.first_hit(org, np.ascontiguousarray(d, dtype=np.float32), seg, pool)
            del org, seg
            ok = np.flatnonzero(fh >= 0)
            if len(ok) == 0:
                continue
            rows = a + ok
            dh = d[ok]
            face[rows] = fh[ok]
            p = eye + (t_near[ok] + th[ok])[:, None] * dh
            fn = scene.face_normals[fh[ok]]
            fn[np.einsum("ij,ij->i", fn, dh) > 0.0] *= -1.0  # face the camera
            pos_w[rows] = p
            nrm_w[rows] = fn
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
    offset_rel: float = 1e-4,
) -> dict:
    """Ground-truth AO per pixel by Monte Carlo ray tracing.

    mesh: ``trimesh.Trimesh`` in world units (or a :class:`RayScene`, to
    reuse one scene across calls; building one for 1.3 M triangles takes
    ~3 s).
    camera: the :class:`~hbao_wgpu.camera.Camera` (its width x height is the
    image size).
    radius: R, the maximum occluder distance in world units (> 0; ``inf``
    allowed: every hit counts with W = 1).
    samples: hemisphere rays per pixel (>= 2 for a standard error);
    :func:`stderr_bound` gives the worst-case standard error.
    estimand: ``'uniform'`` (solid-angle weighting, HBAO's) or ``'cosine'``
    (cosine weighting, a diffuse ray tracer's); see the module docstring.
    seed: seed of the per-pixel random rotations (same seed, same result).
    chunk_rays: AO rays traced per batch; temporary memory is about
    ``70 * chunk_rays`` bytes on top of the per-pixel images, whatever the
    image size and sample count.
    progress: show a tqdm bar over batches (if tqdm is installed).
    attenuation: weight hits by ``W(t) = 1 - t^2/R^2`` (True) or count
    every hit within R (False).  Default: True for 'uniform', False for
    'cosine'.
    offset: ray origins are moved this far (world units) along the normal
    off the surface.  Default (None): ``offset_rel * max(|p|_inf, |p - eye|)``
    per pixel, i.e. relative to the coordinate magnitudes that float32
    rounding scales with (~6e-4 for the closed-form scenes; a scene bounding
    box would be dominated by large ground planes).
    offset_rel: the relative offset used when ``offset`` is None.

    Returns a dict:
    ``ao``      (H, W) float32 AO in [0, 1], 1 = unoccluded, 1 on background;
    ``stderr``  (H, W) float32 per-pixel Monte Carlo standard error (i.i.d.
                formula, conservative for the stratified samples except for
                rare occlusion, see the module docstring; 0 on background;
                NaN if samples == 1);
    ``hit``     (H, W) bool, primary hit;
    ``time_s``  float, wall time of the whole call;
    ``rays``    int, AO rays cast (hit pixels x samples);
    ``rays_per_s`` float, AO rays per second of wall time of the AO stage
                (direction generation, tracing and scoring; primary rays
                excluded);
    ``gbuffer`` the :func:`trace_gbuffer` dict the AO was computed on;
    plus the settings ``radius``, ``samples``, ``estimand``, ``attenuation``.
    """
    t_start = time.perf_counter()
    if estimand not in ESTIMANDS:
        raise ValueError(f"estimand must be one of {ESTIMANDS}, got {estimand!r}")
    radius = float(radius)
    if not radius > 0.0 or math.isnan(radius):
        raise ValueError(f"radius must be > 0 (inf allowed), got {radius!r}")
    samples = _positive_int("samples", samples)
    chunk_rays = _positive_int("chunk_rays", chunk_rays)
    if attenuation is None:
        attenuation = estimand == "uniform"
    attenuation = bool(attenuation)
    if offset is not None and not (float(offset) >= 0.0 and math.isfinite(float(offset))):
        raise ValueError(f"offset must be a finite number >= 0, got {offset!r}")

    scene = _as_scene(mesh)
    gb = trace_gbuffer(scene, camera, chunk_rays=chunk_rays)
    H, W = camera.height, camera.width
    hit_flat = gb["hit"].reshape(-1)
    idx = np.flatnonzero(hit_flat)
    n_pix = len(idx)
    eye = np.asarray(camera.eye, dtype=np.float64)
    # Ray origins (float32, moved off the surface) and normals of the hit
    # pixels, computed in batches to keep float64 temporaries small.
    origins = np.empty((n_pix, 3), dtype=np.float32)
    normals = np.empty((n_pix, 3), dtype=np.float32)
    for a in range(0, n_pix, 1 << 18):
        sel = idx[a : a + (1 << 18)]
        p = gb["position_world"].reshape(-1, 3)[sel]
        nr = gb["normal_world"].reshape(-1, 3)[sel]
        if offset is None:
            eps = offset_rel * np.maximum(np.abs(p).max(axis=1), np.linalg.norm(p - eye, axis=1))
        else:
            eps = np.full(len(sel), float(offset))
        origins[a : a + len(sel)] = p + eps[:, None] * nr
        normals[a : a + len(sel)] = nr
    # Per hit pixel: a Cranley-Patterson shift of u1 and a rotation about the
    # normal (the same as shifting u2), drawn up front so that the result does
    # not depend on how the work is split.
    rng = np.random.default_rng(seed)
    shift = rng.random(n_pix, dtype=np.float32)
    angle = rng.random(n_pix) * (2.0 * math.pi)
    rot_c = np.cos(angle).astype(np.float32)
    rot_s = np.sin(angle).astype(np.float32)
    del angle
    h1, h2 = _hammersley(0, samples, samples)
    h1 = h1.astype(np.float32)
    base_c = np.cos(2.0 * math.pi * h2).astype(np.float32)
    base_s = np.sin(2.0 * math.pi * h2).astype(np.float32)

    finite = math.isfinite(radius)
    r32 = np.float32(radius) if finite else None
    tfar = float(r32) if finite else None
    limit = r32 if finite else np.float32(_MISS_T)

    def block(p0, p1, s0, s1):
        """Sums of W and W^2 over samples s0..s1-1 of hit pixels p0..p1-1."""
        u1 = np.add.outer(shift[p0:p1], h1[s0:s1])
        np.subtract(u1, np.float32(1.0), out=u1, where=u1 >= 1.0)
        if estimand == "uniform":
            z = u1
            r = np.sqrt(np.maximum(1.0 - u1 * u1, 0.0))
        else:
            r = np.sqrt(u1)
            z = np.sqrt(np.maximum(1.0 - u1, 0.0))
        del u1
        c, sn = rot_c[p0:p1, None], rot_s[p0:p1, None]
        x = r * (base_c[s0:s1] * c - base_s[s0:s1] * sn)
        y = r * (base_s[s0:s1] * c + base_c[s0:s1] * sn)
        del r
        nr = normals[p0:p1]
        tg, bt = orthonormal_basis(nr)
        d = np.empty((p1 - p0, s1 - s0, 3), dtype=np.float32)
        for k in range(3):
            d[..., k] = x * tg[:, None, k] + y * bt[:, None, k] + z * nr[:, None, k]
        del x, y, z
        d = d.reshape(-1, 3)
        o = np.repeat(origins[p0:p1], s1 - s0, axis=0)
        if attenuation:
            t = scene.distance(o, d, tfar).reshape(p1 - p0, s1 - s0)
            del o, d
            inside = t < limit
            if finite:
                t /= r32
                w = np.where(inside, 1.0 - t * t, np.float32(0.0))
            else:
                w = inside.astype(np.float32)
            return w.sum(axis=1, dtype=np.float64), (w * w).sum(axis=1, dtype=np.float64)
        occ = scene.occluded(o, d, tfar).reshape(p1 - p0, s1 - s0)
        k = occ.sum(axis=1).astype(np.float64)
        return k, k

    # Each task holds at most chunk_rays / threads rays, and at most `threads`
    # tasks run at once, so at most chunk_rays rays are in memory.
    task_rays = max(1, chunk_rays // scene.threads)
    pix_block = max(1, task_rays // samples)
    smp_block = min(samples, task_rays)
    blocks = [
        (p0, min(n_pix, p0 + pix_block), s0, min(samples, s0 + smp_block))
        for p0 in range(0, n_pix, pix_block)
        for s0 in range(0, samples, smp_block)
    ]
    sum_w = np.zeros(n_pix)
    sum_w2 = np.zeros(n_pix)
    bar = _progress(len(blocks), progress, "trace_ao")
    t_ao = time.perf_counter()
    with ThreadPoolExecutor(scene.threads) as pool:
        for (p0, p1, _, _), (s_w, s_w2) in zip(blocks, pool.map(lambda b: block(*b), blocks), strict=False):
            sum_w[p0:p1] += s_w
            sum_w2[p0:p1] += s_w2
            if bar is not None:
                bar.update(1)
    t_ao = time.perf_counter() - t_ao
    if bar is not None:
        bar.close()

    mean = sum_w / samples
    if samples > 1:
        var = np.maximum(sum_w2 - samples * mean * mean, 0.0) / (samples - 1)
        err = np.sqrt(var / samples)
    else:
        err = np.full(n_pix, np.nan)
    ao = np.ones(H * W, dtype=np.float32)
    ao[idx] = 1.0 - mean
    stderr = np.zeros(H * W, dtype=np.float32)
    stderr[idx] = err
    rays = n_pix * samples
    return {
        "ao": ao.reshape(H, W),
        "stderr": stderr.reshape(H, W),
        "hit": gb["hit"],
        "time_s": time.perf_counter() - t_start,
        "rays": rays,
        "rays_per_s": rays / t_ao if t_ao > 0 else float("nan"),
        "gbuffer": gb,
        "radius": radius,
        "samples": samples,
        "estimand": estimand,
        "attenuation": attenuation,
    }
