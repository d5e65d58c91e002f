"""The Dask runner: one task per mesh; every worker process lazily makes its own
Renderer (module-level cache), renders and writes to the shared ``out_dir``; the
client gathers the records and writes the manifest.  (Named dask_runner, not dask,
so that it can never be mistaken for the dask package.)"""

from __future__ import annotations

import os
import threading
import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..framing import frame_bounds
from .work import base_record, err, finish_record, render_one, timed_load

if TYPE_CHECKING:  # the GPU layer (wgpu) is imported only when a worker renders
    from ..gpu import Renderer

_LOCK = threading.Lock()  # a Renderer is not safe to share between threads
_renderer: Renderer | None = None  # this process's, made on first use


def worker_renderer() -> Renderer:
    """This process's Renderer, created on first use (each Dask worker holds one
    device).  The caller holds _LOCK."""
    global _renderer
    if _renderer is None:
        from ..gpu import Renderer

        _renderer = Renderer()
    return _renderer


def run_mesh_job(job, cfg, item_timeout_s=None) -> list[dict]:
    """Load, render and write every item of one mesh; returns the manifest records.
    Runs in a Dask worker (or anywhere); never raises for a bad mesh or item (a
    worker with no device raises: its task fails, `_failed_records`)."""
    loaded, load_ms = timed_load(job.mesh, item_timeout_s)
    with _LOCK:
        mesh: _Uploaded | Exception = loaded if isinstance(loaded, Exception) else _upload(loaded)
        recs = []
        for item in job.items:
            rec = base_record(item, cfg)
            rec["load_ms"] = load_ms
            if isinstance(mesh, Exception):
                rec["error"] = f"loading mesh: {err(mesh)}"
                recs.append(rec)
                continue
            try:
                done = render_one(mesh.renderer, mesh.gmesh, mesh.framed, item, cfg)
            except Exception as e:
                rec["error"] = f"rendering: {err(e)}"
                recs.append(rec)
                continue
            recs.append(finish_record(rec, item, done, cfg)[0])
    return recs


class _Uploaded(NamedTuple):
    renderer: Renderer
    gmesh: object  # the mesh on the GPU (gpu.GpuMesh)
    framed: np.ndarray  # its framed box: what orbit views frame, and a 'scene' radius's size


def _upload(soup) -> _Uploaded | Exception:
    """A loaded mesh on this worker's device, or the upload's error."""
    r = worker_renderer()
    try:
        return _Uploaded(r, r.upload(soup), frame_bounds(soup))
    except Exception as e:
        return e


MAX_LOCAL_WORKERS = 64  # "local:N": each worker is a process holding a device


def local_workers(dask) -> int | None:
    """N of a "local" (2) or "local:N" address, None for any other address or a Client;
    ValueError for a "local:" whose N is not an integer in [1, MAX_LOCAL_WORKERS]:
    "local:0" and "local:-3" waited forever for workers, and "localhost:8786" (a
    scheduler's address) started 8786 local workers
    (tests/cpu/test_reliability_26.py::test_dask_local_workers_are_checked)."""
    if not isinstance(dask, str) or not (dask == "local" or dask.startswith("local:")):
        return None
    if dask == "local":
        return 2
    text = dask.split(":", 1)[1]
    n = int(text) if text.strip().isdigit() else 0
    if not 1 <= n <= MAX_LOCAL_WORKERS:
        raise ValueError(
            f"--dask {dask!r}: local:N needs N, the number of local worker processes, an integer in "
            f"[1, {MAX_LOCAL_WORKERS}]; a scheduler is given by its address (tcp://host:port)"
        )
    return n


def _client(dask):
    """(client, what to close afterwards or None) for a Client, an address or "local:N"."""
    from distributed import Client

    if not isinstance(dask, str):
        return dask, None
    n = local_workers(dask)
    if n is not None:
        from distributed import LocalCluster

        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster), cluster
    client = Client(dask)
    return client, client


def _failed_records(job, cfg, e) -> list[dict]:
    recs = []
    for it in job.items:
        rec = base_record(it, cfg)
        rec.update(error=f"dask task: {err(e)}", worker=None)
        recs.append(rec)
    return recs


def run_dask(jobs, cfg, dask, record, item_timeout_s=None):
    """Run the jobs on Dask, `record` each returned record; returns a worker's adapter info."""
    from distributed import as_completed

    client, own = _client(dask)
    try:
        futs = [
            client.submit(
                run_mesh_job,
                j,
                cfg,
                item_timeout_s,
                pure=False,
                key=f"hbao-mesh-{j.mesh_index}-{os.getpid()}-{time.time_ns()}",
            )
            for j in jobs
        ]
        try:
            for fut in as_completed(futs):
                try:
                    recs = fut.result()
                except Exception as e:  # the worker died or the task raised
                    recs = _failed_records(jobs[futs.index(fut)], cfg, e)
                for r in recs:
                    record(r)
        except KeyboardInterrupt:
            client.cancel(futs)
            raise
        try:
            return client.submit(_worker_adapter, pure=False).result()
        except Exception:
            return None
    finally:
        if own is not None:
            client.close()
            if own is not client:
                own.close()


def _worker_adapter() -> dict:
    with _LOCK:
        return worker_renderer().adapter_info
