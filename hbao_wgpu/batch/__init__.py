"""Offscreen batch rendering: many meshes x many views, one device, resumable.

    from hbao_wgpu.batch import run_batch, OrbitViews
    summary = run_batch("meshes/", OrbitViews(10, elevations=(15, 35)), "out/",
                        width=256, height=256, png_bits=16, npy=True)

Work is planned as one *item* per (mesh, view) (`planning`).  An item's id is made
from the mesh's path relative to its input root (folder, glob, list file) and the
view index, so ids are unique and do not change when other files are added; two
meshes that would share an id are refused before rendering.  For each item the AO
is written as a grey PNG (8 or 16 bit) and/or float32 .npy, optionally with the
G-buffer (H, W, 4) .npy, into ``out_dir``; every item gets one line in
``out_dir/manifest.jsonl`` (id, mesh, view: every field of the Camera used,
projection: its kind, output paths, settings, the absolute AO radius used, per-pass
GPU times, status, error), appended whole or not at all
(`manifest`).  Orbit views frame each mesh's framed box and a 'scene' radius is a
fraction of it (`hbao_wgpu.framing`: a flat ground much larger than the rest is left
out).

One batch at a time per output folder: the run holds a lock on it (`lock`).  All
views and options are validated before any rendering (`inputs`).  Locally
(`local`) a loader thread reads meshes (each within ``item_timeout_s``), the main
thread renders, a writer thread writes files and then the record; with ``dask=``
(`dask_runner`) each mesh is one task on a worker with its own Renderer.

Faults (a mesh that does not load, loads too slowly or is invalid, a failed write)
are recorded as ``status: "failed"`` with the error and the batch goes on; with an
item time limit meshes load in a child process that is killed when a load runs over
it (`loader`).  A full disk stops the run (the error names the file), after the
manifest and summary.json are written (into room reserved when the run started);
summary.json is written on every stop.  What inputs may make the batch read is
bounded (hbao_wgpu.bounds, docs/limits.md).  Running the same batch again skips items whose manifest record is ``ok``,
whose key (mesh path, size and modification time, view, settings, outputs) matches
and whose files hold what the record's SHA-256 checksums say; everything else is
(re)rendered.  The manifest is compacted
(one line per item, latest record wins) at the start and the end of a run when that
changes it; a torn last line left by a killed run is dropped.  A finished batch on
read-only media can be checked (a run with nothing to render writes nothing).

At the end of a run (not an interrupted one) the contact sheets
(``contact_sheet.png``, a grid of at most 64 thumbnails, then
``contact_sheet_002.png``...) and ``index.html`` (every item: thumbnail, id, mesh,
view, status, error) are rebuilt from the manifest for the whole plan (`sheet`);
``contact_sheet=False`` turns them off.
"""

from __future__ import annotations

import errno
import os
import time
from dataclasses import dataclass, field

from ..checks import boolean, integer, number
from ..files import make_folder
from ..framing import radius_defaults
from ..settings import Settings
from .dask_runner import local_workers, run_dask, run_mesh_job, worker_renderer
from .inputs import (
    MESH_EXTENSIONS,
    OrbitViews,
    camera_dict,
    check_items,
    collect_inputs,
    collect_named_inputs,
    load_camera_list,
    resolve_camera,
    validate_spec,
    view_specs,
)
from .local import LocalRun
from .lock import OutputInUse, OutputLock
from .manifest import (
    MANIFEST,
    SUMMARY,
    ManifestWriter,
    clean_temporaries,
    item_complete,
    read_manifest,
    read_manifest_state,
    reserve_summary_room,
    write_manifest_atomic,
    write_summary,
)
from .planning import BatchConfig, Item, MeshJob, mesh_id, plan
from .progress import Progress
from .sheet import INDEX, SHEET, flagged_items, write_pictures
from .work import load_mesh

__all__ = [
    "MANIFEST",
    "MESH_EXTENSIONS",
    "INDEX",
    "SHEET",
    "SUMMARY",
    "BatchConfig",
    "Item",
    "MeshJob",
    "OrbitViews",
    "OutputInUse",
    "Progress",
    "camera_dict",
    "collect_inputs",
    "collect_named_inputs",
    "item_complete",
    "load_camera_list",
    "load_mesh",
    "mesh_id",
    "plan",
    "read_manifest",
    "resolve_camera",
    "run_batch",
    "run_mesh_job",
    "validate_spec",
    "view_specs",
    "worker_renderer",
]


@dataclass
class _State:
    """What a run works from and what it has recorded so far."""

    cfg: BatchConfig
    items: list
    old: dict
    done: set
    todo: list
    read_only: bool
    dirty: bool  # the manifest on disk differs from its compacted form
    new: dict = field(default_factory=dict)

    @property
    def mpath(self) -> str:
        return os.path.join(self.cfg.out_dir, MANIFEST)

    @property
    def n_todo(self) -> int:
        return sum(len(j.items) for j in self.todo)


def _start(jobs, cfg: BatchConfig, resume: bool, lock: OutputLock) -> _State:
    """Read the manifest, decide what to render, compact the manifest if needed."""
    if not lock.read_only:
        clean_temporaries(cfg.out_dir)  # safe: the lock says no other run writes here
    old, dirty = read_manifest_state(os.path.join(cfg.out_dir, MANIFEST))
    items = [it for j in jobs for it in j.items]
    done = {it.id for it in items if resume and item_complete(it, old.get(it.id), cfg.out_dir)}
    todo = [MeshJob(j.mesh, j.mesh_index, [it for it in j.items if it.id not in done]) for j in jobs]
    st = _State(cfg, items, old, done, [j for j in todo if j.items], lock.read_only, dirty)
    why = lock.why  # the error that made the folder read-only, or None
    if why is not None and st.n_todo:
        raise OSError(
            why.errno,
            f"output folder {cfg.out_dir} cannot be written ({why.strerror}): {st.n_todo} of "
            f"{len(items)} items still need rendering",
        )
    if st.dirty and not st.read_only:
        write_manifest_atomic(st.mpath, old.values())  # drop torn lines and superseded records
        st.dirty = False
    if st.n_todo and not st.read_only:
        _check_fixed_names(cfg)
        reserve_summary_room(cfg.out_dir)
    return st


def _check_fixed_names(cfg: BatchConfig) -> None:
    """OSError before anything is rendered when a file the batch writes at its end is a
    folder (summary.json as a folder failed with "[Errno 21] Is a directory" after every
    item was rendered: tests/cpu/test_reliability_26.py::test_fixed_output_names_that_are_folders)."""
    names = [SUMMARY] + ([SHEET, INDEX] if cfg.contact_sheet else [])
    for name in names:
        path = os.path.join(cfg.out_dir, name)
        if os.path.isdir(path):
            raise OSError(
                errno.EISDIR,
                f"{path} is a folder: the batch writes its {name} there at the end; "
                "remove it (or choose another --out) and run again",
            )


def _execute(st: _State, prog: Progress, renderer, dask, opts: dict):
    """Render what is to do; returns (adapter info, interrupted, error or None)."""
    if not st.n_todo:
        return None, False, None
    mw = ManifestWriter(st.mpath)

    def record(rec):
        mw.append(rec)
        st.new[rec["id"]] = rec
        prog.update(rec["status"] == "ok")

    adapter, interrupted, error = None, False, None
    try:
        if dask is not None:
            adapter = run_dask(st.todo, st.cfg, dask, record, opts["item_timeout_s"])
        else:
            if renderer is None:
                from ..gpu import default_renderer

                renderer = default_renderer()
            adapter = renderer.adapter_info
            LocalRun(st.todo, st.cfg, renderer, record, **opts).run()
    except KeyboardInterrupt:
        interrupted = True
    except Exception as e:  # a full disk, no device...: recorded in the summary, raised after it
        error = e
    finally:
        try:
            mw.close()
        except OSError as e:
            error = error or e
        prog.close()
    return adapter, interrupted, error


def _final_manifest(st: _State, error):
    """(the records now, error): the manifest rewritten compacted, in plan order, if
    this run added to it.  A failed rewrite leaves the appended manifest, whole, in
    place; its error is kept unless one came first."""
    final = {**st.old, **st.new}
    if st.new and not st.read_only:
        order = {it.id: i for i, it in enumerate(st.items)}
        recs = sorted(final.values(), key=lambda r: (order.get(r["id"], len(order)), r["id"]))
        try:
            write_manifest_atomic(st.mpath, recs)
        except OSError as e:
            error = error or e
    return final, error


def _summarize(st: _State, final: dict, adapter, interrupted: bool, error, wall: float) -> dict:
    """The summary; ``ok`` counts the items whose files are all there now, so a
    record that says ok over a missing file is not counted (test_summary_counts_files)."""
    complete = [it for it in st.items if item_complete(it, final.get(it.id), st.cfg.out_dir)]
    ok_ids = {it.id for it in complete}
    failed = [final[it.id] for it in st.items if final.get(it.id, {}).get("status", "ok") != "ok"]
    missing = [it.id for it in st.items if it.id not in ok_ids and final.get(it.id, {}).get("status", "ok") == "ok"]
    return {
        "total": len(st.items),
        "skipped": len(st.done),
        "rendered": len(st.new),
        "ok": len(complete),
        "failed": len(failed),
        "missing": len(missing),
        "missing_items": missing[:20],
        "failed_items": [
            {"id": r["id"], "mesh": r["mesh"], "error": _short(str(r["error"]), 1000)} for r in failed[:20]
        ],
        "outputs_planned": sum(len(it.outputs) for it in st.items),
        "outputs_written": len({f for it in complete for f in it.outputs.values()}),
        "manifest": st.mpath,
        "out_dir": st.cfg.out_dir,
        "wall_s": wall,
        "items_per_s": len(st.new) / wall if wall > 0 else None,
        "adapter": {k: adapter.get(k) for k in ("device", "adapter_type", "backend_type")} if adapter else None,
        "interrupted": interrupted,
        "read_only": st.read_only,
        "error": None if error is None else _short(f"{type(error).__name__}: {error}", 2000),
    }


def _short(text: str, n: int) -> str:
    """`text` cut to at most n characters, so the summary fits the room reserved for it."""
    return text if len(text) <= n else text[: n - 20] + f" ... ({len(text)} characters)"


def _pictures(st: _State, final: dict, interrupted: bool, error):
    """({"contact_sheets": names, "index": name or None}, error): the sheets and
    index.html rebuilt from the records of the whole plan, unless turned off, the
    folder is read-only or the run was interrupted (a stop should be quick; the
    resumed run rebuilds them).  A write error is kept unless one came first."""
    cfg = st.cfg
    made: dict = {"contact_sheets": [], "index": None}
    if not cfg.contact_sheet or st.read_only or interrupted:
        return made, error
    try:
        made.update(contact_sheets=write_pictures(cfg.out_dir, st.items, final, cfg.width, cfg.height), index=INDEX)
    except Exception as e:  # a full disk, or a picture that cannot be read: the summary is still written
        error = error or e
    return made, error


def _conclude(st: _State, adapter, interrupted: bool, error, t_start: float):
    """(summary, error): the manifest compacted, the pictures rebuilt, the summary made
    and written (unless the folder is read-only); a write error is kept unless one came first."""
    final, error = _final_manifest(st, error)
    made, error = _pictures(st, final, interrupted, error)
    summary = {**_summarize(st, final, adapter, interrupted, error, time.perf_counter() - t_start), **made}
    try:
        flagged = flagged_items(st.items, final, st.cfg.out_dir)  # sheet.picture_facts: out of frame, no occlusion
        summary.update(flagged=len(flagged), flagged_items=flagged[:20])
    except Exception as e:  # the summary is written whatever stopped the run
        error = error or e
    if not st.read_only:
        try:
            write_summary(st.cfg.out_dir, summary)  # on a full disk too: into the room reserved at the start
        except OSError as e:
            error = error or e
    return summary, error


TMP_SUFFIX = 32  # an atomic write's ".tmp<pid>-<thread id>.npy", at most


def _check_name_length(jobs, out_dir: str) -> None:
    """ValueError before rendering when an output's name (with its temporary's suffix)
    is longer than the output folder's file system allows (ids are cut to
    planning.MAX_ID_LENGTH, which fits the usual 255 bytes; some file systems allow
    fewer: "File name too long" came after rendering)."""
    try:
        name_max = os.pathconf(out_dir, "PC_NAME_MAX")
    except (OSError, ValueError):
        return
    longest = max((f for j in jobs for it in j.items for f in it.outputs.values()), key=len, default="")
    if len(longest.encode()) + TMP_SUFFIX > name_max:
        raise ValueError(
            f"output names such as {longest!r} ({len(longest.encode())} bytes, with a temporary's suffix "
            f"{len(longest.encode()) + TMP_SUFFIX}) are longer than the {name_max} bytes the file system of "
            f"{out_dir} allows in a name: use an output folder on another file system, or shorter mesh paths"
        )


def _options(throttle_s, queue_size, item_timeout_s) -> dict:
    return {
        "throttle_s": number("throttle_s", throttle_s, 0.0, unit="s"),
        "queue_size": integer("queue_size", queue_size, 1),
        "item_timeout_s": None if item_timeout_s is None else number("item_timeout_s", item_timeout_s, 1e-3, unit="s"),
    }


def run_batch(
    inputs,
    views,
    out_dir,
    settings: Settings | None = None,
    *,
    width: int = 256,
    height: int = 256,
    png: bool = True,
    png_bits: int = 8,
    npy: bool = False,
    gbuffer: bool = False,
    resume: bool = True,
    renderer=None,
    dask=None,
    quiet: bool = False,
    progress_stream=None,
    throttle_s: float = 0.0,
    recursive: bool = False,
    queue_size: int = 8,
    item_timeout_s: float | None = None,
    contact_sheet: bool = True,
) -> dict:
    """Render AO for every (mesh, view) of a batch; see the module docstring.

    inputs: folder / glob / list file / mesh path, or a list of these (`collect_inputs`).
    settings: None means the CLI's default, Settings(radius=0.5, radius_unit='scene'):
      half of each mesh's framed bounding radius (hbao_wgpu.framing.radius_defaults).
    views: OrbitViews, an int (orbit views), a camera list JSON path, or Camera / view dicts.
    renderer: the Renderer (default: the process-wide one); dask: None (local), a
      distributed.Client, a scheduler address or "local:N".  throttle_s: pause per item;
      item_timeout_s: time limit for loading each mesh (None: none); contact_sheet:
      write contact_sheet*.png and index.html at the end (`sheet`).
    Returns the summary (also in out_dir/summary.json).  Raises OutputInUse when another
    batch holds out_dir, KeyboardInterrupt(summary) when interrupted, and a run-stopping
    error (a full disk) after the manifest and summary are written.
    """
    t_start = time.perf_counter()
    # No settings: the CLI's default, a radius of half each mesh's framed bounding radius.
    settings = Settings(**radius_defaults({})) if settings is None else settings
    cfg = BatchConfig(os.fspath(out_dir), settings, width, height, png, png_bits, npy, gbuffer, contact_sheet)
    opts = _options(throttle_s, queue_size, item_timeout_s)
    local_workers(dask)  # a bad "local:N" before anything is planned or written
    meshes = collect_named_inputs(inputs, recursive=boolean("recursive", recursive))
    if not meshes:
        deeper = [] if recursive else collect_named_inputs(inputs, recursive=True)
        hint = (
            f"; {len(deeper)} mesh file(s) lie in subfolders (e.g. {deeper[0][0]}): add --recursive (recursive=True)"
            if deeper
            else f" (looked for {', '.join(MESH_EXTENSIONS)})"
        )
        raise ValueError(f"no mesh files found in {inputs!r}{hint}")
    specs = view_specs(views, (cfg.width, cfg.height), len(meshes))  # every camera checked before rendering
    check_items(len(meshes), len(specs))
    jobs = plan(meshes, specs, cfg)
    try:
        make_folder(cfg.out_dir, "give --out (out_dir) a folder, new or existing, not a file")
    except OSError as e:
        raise OSError(e.errno, f"cannot make the output folder {cfg.out_dir}: {e.strerror or e}") from None
    _check_name_length(jobs, cfg.out_dir)
    with OutputLock(cfg.out_dir) as lock:
        st = _start(jobs, cfg, boolean("resume", resume), lock)
        prog = Progress(st.n_todo, quiet=boolean("quiet", quiet), stream=progress_stream)
        prog.log(
            f"batch: {len(meshes)} meshes x {len(specs)} views = {len(st.items)} items; "
            f"{len(st.done)} already complete, {st.n_todo} to render -> {cfg.out_dir}"
        )
        adapter, interrupted, error = _execute(st, prog, renderer, dask, opts)
        summary, error = _conclude(st, adapter, interrupted, error, t_start)
    if error is not None:
        raise error
    if interrupted:
        raise KeyboardInterrupt(summary)
    return summary
