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
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from tqdm.auto import tqdm

from ..camera import Camera
from ..checks import boolean, choice, integer, number
from .ao_rays import _AoJob, _CurvedJob
from .ray_scene import _PRIMARY_BATCH, RayScene, _as_scene, trace_gbuffer
from .sampling import (
    ESTIMANDS,
    OFFSET_REL,
    check_radius,
    hemisphere_directions,
    offset_origins,
    orthonormal_basis,
    resolve_attenuation,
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
