"""A Renderer shared by threads gives every call its own picture: threads with
their own cameras, image sizes and settings, each result compared bit for bit with
the same render made alone (the renderer's lock serialises the GPU work)."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import hbao_wgpu as hb
from hbao_wgpu.gpu import Renderer

SETTINGS = [
    hb.Settings(),
    hb.Settings(estimator="gtao", blur="bilateral"),
    hb.Settings(blur="none", directions=4, steps=3),
    hb.Settings(blur="gaussian_wide", blur_passes=3, depth_encoding="linear"),
]
SIZES = [(32, 32), (40, 24), (24, 40), (48, 48)]


def _jobs(n):
    """n (camera, settings) pairs: orbit cameras around the demo scene, mixed sizes
    and settings, so any mix-up of camera, size or constants shows in the image."""
    mesh = hb.demo_scene()
    lo, hi = mesh.bounds
    jobs = []
    for i in range(n):
        w, h = SIZES[i % len(SIZES)]
        cam = hb.Camera.around_bounds((lo, hi), azimuth_deg=17.0 * i, elevation_deg=20 + i % 30, width=w, height=h)
        jobs.append((cam, SETTINGS[(i // 2) % len(SETTINGS)]))
    return mesh, jobs


def test_threads_sharing_a_renderer_get_their_own_pictures(renderer):
    mesh, jobs = _jobs(48)
    gmesh = renderer.upload(mesh)
    alone = [renderer.render(gmesh, cam, s).ao for cam, s in jobs]
    with ThreadPoolExecutor(max_workers=4) as pool:
        # half the threads pass the mesh itself (uploaded in the thread), half the GPU copy
        together = list(pool.map(lambda k: renderer.render(mesh if k % 2 else gmesh, *jobs[k]).ao, range(len(jobs))))
    wrong = [k for k, (a, b) in enumerate(zip(alone, together, strict=True)) if not np.array_equal(a, b)]
    assert not wrong, f"{len(wrong)} of {len(jobs)} threaded renders differ from the same render alone: {wrong}"


def test_submitted_renders_from_threads_read_back_their_own_results(renderer):
    """submit() in one thread, result() in another: the staging buffers belong to the
    submission, so the order of read-backs does not matter."""
    mesh, jobs = _jobs(16)
    gmesh = renderer.upload(mesh)
    alone = [renderer.render(gmesh, cam, s).ao for cam, s in jobs]
    pending = [renderer.submit(gmesh, cam, s) for cam, s in jobs]
    with ThreadPoolExecutor(max_workers=4) as pool:
        got = list(pool.map(lambda k: pending[k].result().ao, reversed(range(len(jobs)))))[::-1]
    assert all(np.array_equal(a, b) for a, b in zip(alone, got, strict=True))


def test_default_renderer_is_created_once_under_threads(monkeypatch, renderer):
    import hbao_wgpu.gpu as gpu

    made = []
    monkeypatch.setattr(gpu, "_default_renderer", None)
    monkeypatch.setattr(gpu, "Renderer", lambda: made.append(1) or Renderer(renderer.device))
    barrier = threading.Barrier(6)

    def get(_):
        barrier.wait()
        return gpu.default_renderer()

    with ThreadPoolExecutor(max_workers=6) as pool:
        got = list(pool.map(get, range(6)))
    assert len(made) == 1 and all(r is got[0] for r in got)
