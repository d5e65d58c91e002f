"""One item's work, shared by the local and the Dask runner: load a mesh (within a
time limit), render a view, write its files, fill its manifest record."""

from __future__ import annotations

import errno
import os
import socket
import time
from dataclasses import asdict
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..files import naming, write_npy, write_png  # atomic: temporary file, then rename
from ..framing import resolve_radius
from .inputs import camera_dict, resolve_camera
from .planning import BatchConfig, Item

if TYPE_CHECKING:
    from ..camera import Camera
    from ..scene import TriangleSoup

DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def base_record(item: Item, cfg: BatchConfig) -> dict:
    return {
        "id": item.id,
        "mesh": item.mesh,
        "mesh_index": item.mesh_index,
        "view_index": item.view_index,
        "view_spec": item.view,
        "view": None,
        "outputs": {},
        "settings": asdict(cfg.settings),
        "radius": None,  # the absolute AO radius used, view units (AOResult.radius)
        "picture": None,  # sheet.picture_facts of the AO: coverage, occlusion, flags
        "times_ms": None,
        "render_ms": None,
        "load_ms": None,
        "write_ms": None,
        "status": "failed",
        "error": None,
        "worker": worker_name(),
        "key": item.key,
    }


def err(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


def load_mesh(path: str) -> TriangleSoup:
    """Read and validate a mesh; raises ValueError for bad files."""
    from ..scene import to_soup

    return to_soup(path)  # raises ValueError for empty or invalid meshes


def load_within(path: str, limit_s: float | None) -> TriangleSoup:
    """`load_mesh`, in this process when there is no limit (None); with one, in this
    process's loader process (`loader.shared_loader`), which is killed when the load runs
    over `limit_s` seconds (a TimeoutError), so one file that takes forever to load
    neither stalls the batch nor goes on loading after its item has failed
    (test_item_time_limit_skips_a_slow_mesh, test_item_timeout_stops_the_load)."""
    if limit_s is None:
        return load_mesh(path)
    from .loader import shared_loader

    return shared_loader().load(path, limit_s)


def timed_load(path: str, limit_s: float | None) -> tuple[TriangleSoup | Exception, float]:
    """(the mesh, or the error that loading it raised; load ms)."""
    t0 = time.perf_counter()
    loaded: TriangleSoup | Exception
    try:
        loaded = load_within(path, limit_s)
    except Exception as e:
        loaded = e
    return loaded, (time.perf_counter() - t0) * 1e3


def submit_one(renderer, gmesh, bounds, item: Item, cfg: BatchConfig):
    """Queue one item on the GPU: (camera, PendingRender) or raises.  bounds: the mesh's
    framed box (framing.frame_bounds), which orbit views frame and a 'scene' radius is
    a fraction of (test_batch_frames_and_records_the_radius)."""
    cam = resolve_camera(item.view, bounds, cfg.width, cfg.height)
    settings = resolve_radius(cfg.settings, bounds)
    # The G-buffer comes back for the contact sheet's shaded preview and flags too (sheet.preview).
    return cam, renderer.submit(gmesh, cam, settings, intermediates=cfg.gbuffer or cfg.contact_sheet)


class Rendered(NamedTuple):
    """One item read back from the GPU: what `finish_record` writes and records.  One
    object, not a tuple spread over positional parameters, so that adding a field
    cannot shift the others (test_batch_frames_and_records_the_radius)."""

    cam: Camera  # what it was rendered with
    times: dict[str, float] | None  # GPU ms per pass that ran
    render_ms: float  # wall time of the render
    arrays: dict[str, np.ndarray]  # "ao", and "gbuffer" when asked for
    radius: float  # the absolute AO radius used, view units
    preview: np.ndarray | None = None  # the contact sheet's shaded thumbnail (sheet.preview)
    picture: dict | None = None  # sheet.picture_facts: coverage, occlusion, flags


def collect_one(cam, pending, cfg: BatchConfig) -> Rendered:
    """Read a queued item back, or raises."""
    from .sheet import picture_facts, preview

    res = pending.result()
    arrays = {"ao": res.ao}
    if cfg.gbuffer:
        arrays["gbuffer"] = res.gbuffer
    times = {k: float(v) for k, v in res.times_ms.items()} if res.times_ms else None
    g = res.gbuffer
    look = preview(res.ao, g, cfg.width, cfg.height) if g is not None and cfg.contact_sheet else None
    facts = picture_facts(res.ao, g) if g is not None else None
    return Rendered(cam, times, float(res.wall_ms), arrays, float(res.radius), look, facts)


def render_one(renderer, gmesh, bounds, item: Item, cfg: BatchConfig) -> Rendered:
    """Render one item at once, or raises."""
    cam, pending = submit_one(renderer, gmesh, bounds, item, cfg)
    return collect_one(cam, pending, cfg)


def write_preview(item: Item, look: np.ndarray | None, cfg: BatchConfig) -> None:
    """The item's shaded thumbnail into out/.previews/, or an older one removed when
    there is none, so the sheet never shows a preview of an earlier render."""
    from .sheet import preview_path

    path = preview_path(cfg.out_dir, item.id)
    if look is None:
        if os.path.exists(path):
            os.remove(path)
        return
    os.makedirs(os.path.dirname(path), exist_ok=True)
    try:
        write_png(path, look, 8)
    except OSError as e:
        raise naming(path, e) from e


def write_outputs(item: Item, arrays: dict, cfg: BatchConfig) -> dict:
    """Write an item's files; returns {kind: "sha256:<hex>"} of what was written (the
    record's checksums, which a resume verifies: `manifest.item_complete`).  An OSError
    names the file that could not be written (test_full_disk_on_outputs_names_the_file)."""
    sums = {}
    for kind, name in item.outputs.items():
        path = os.path.join(cfg.out_dir, name)
        try:
            if kind == "png":
                digest = write_png(path, arrays["ao"], cfg.png_bits)
            elif kind == "npy":
                digest = write_npy(path, np.ascontiguousarray(arrays["ao"], np.float32))
            elif kind == "gbuffer":
                digest = write_npy(path, np.ascontiguousarray(arrays["gbuffer"], np.float32))
            else:
                continue
        except OSError as e:
            raise naming(path, e) from e
        sums[kind] = f"sha256:{digest}"
    return sums


def finish_record(rec: dict, item: Item, done: Rendered, cfg: BatchConfig) -> tuple[dict, OSError | None]:
    """(record, disk-full error or None): the files written and the record filled in;
    a failed write is recorded in it, and returned as well when the disk is full (the
    run then stops: every following item would fail the same way)."""
    t0 = time.perf_counter()
    fatal = None
    try:
        sums = write_outputs(item, done.arrays, cfg)
        write_preview(item, done.preview, cfg)
        rec.update(status="ok", outputs=dict(item.outputs), checksums=sums, error=None)
    except Exception as e:  # a full disk, a permission problem...
        rec.update(status="failed", error=f"writing outputs: {err(e)}")
        fatal = e if isinstance(e, OSError) and e.errno in DISK_FULL else None
    rec.update(
        view=camera_dict(done.cam),  # Camera(**view) is the camera (test_cameras.py: the manifest)
        projection=done.cam.kind,
        radius=done.radius,
        picture=done.picture,
        times_ms=done.times,
        render_ms=done.render_ms,
        write_ms=(time.perf_counter() - t0) * 1e3,
    )
    return rec, fatal
