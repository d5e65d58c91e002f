"""Offscreen batch rendering: many meshes x many views, one device, resumable.

    from hbao_wgpu.batch import run_batch, OrbitViews
    summary = run_batch("meshes/", OrbitViews(10, elevations=(15, 35)), "out/",
                        width=256, height=256, png_bits=16, npy=True)

Work is planned as one *item* per (mesh, view).  For each item the AO is
written as a grey PNG (8 or 16 bit) and/or float32 .npy, optionally with the
G-buffer (H, W, 4) .npy, into ``out_dir``; every item gets one line in
``out_dir/manifest.jsonl`` (id, mesh, view, output paths, settings, per-pass
GPU times, status, error).

Pipeline of a local run (one `Renderer`, so one device, pipelines and
textures for the whole run):

* a *loader thread* reads and validates the next mesh (trimesh + `to_soup`)
  while the GPU works on the current one;
* the *main thread* uploads each mesh once and renders its views (all wgpu
  calls stay on this thread);
* a *writer thread* encodes PNG/.npy files, writes them atomically
  (temporary file, then rename) and appends the manifest line -- so file
  writing is off the GPU's path.  An item's manifest line is written only after
  all its files are in place, so "ok in the manifest" implies "files whole".

Faults (a mesh that does not load or is invalid, a bad camera, a failed
write) are recorded as ``status: "failed"`` with the error and the batch goes
on.  Running the same batch again skips items whose manifest record is ``ok``,
whose key (mesh path, size and modification time, view, settings, outputs)
matches and whose files exist;
everything else is (re)rendered.  The manifest is compacted (one line per item,
latest record wins) at the start and the end of a run; a torn last line left by
a killed run is dropped.

With ``dask=`` (a `distributed.Client`, a scheduler address, or
``"local:N"``) each mesh becomes one task; every worker process lazily makes its
own Renderer (module-level cache), renders and writes to the shared
``out_dir``; the client gathers the records and writes the same manifest.
"""

from __future__ import annotations

import glob as _glob
import hashlib
import json
import math
import os
import queue
import re
import socket
import sys
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..camera import MAX_SIDE, Camera
from ..files import is_temporary, write_text
from ..settings import Settings

MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
MANIFEST = "manifest.jsonl"
SUMMARY = "summary.json"


# ====================================================================== inputs
def _is_glob(s: str) -> bool:
    return any(c in s for c in "*?[")


def collect_inputs(inputs, recursive: bool = False) -> list[str]:
    """Mesh paths from a folder, a glob, a list file (one path a line, '#' comments,
    relative to the list file), a single mesh file, or a sequence of these.

    Order: as given; folders and globs sorted.  Duplicates are dropped.  Paths that
    do not exist are kept (they are recorded as failed items, not silently lost).
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out: list[str] = []
    for inp in inputs:
        s = os.fspath(inp)
        if os.path.isdir(s):
            if recursive:
                found = [os.path.join(d, f) for d, _, fs in os.walk(s) for f in fs]
            else:
                found = [os.path.join(s, f) for f in os.listdir(s)]
            out += sorted(p for p in found if os.path.isfile(p) and p.lower().endswith(MESH_EXTENSIONS))
        elif _is_glob(s) and not os.path.exists(s):
            out += sorted(p for p in _glob.glob(s, recursive=True) if os.path.isfile(p))
        elif s.lower().endswith(MESH_EXTENSIONS):
            out.append(s)
        elif os.path.isfile(s):  # a list file
            base = os.path.dirname(os.path.abspath(s))
            with open(s, encoding="utf-8") as fh:
                for line in fh:
                    line = line.strip()
                    if line and not line.startswith("#"):
                        out.append(line if os.path.isabs(line) else os.path.join(base, line))
        else:
            raise ValueError(
                f"input {s!r} is not a folder, a glob that matches files, a mesh file "
                f"({', '.join(MESH_EXTENSIONS)}) or a list file"
            )
    seen, uniq = set(), []
    for p in out:
        k = os.path.abspath(p)
        if k not in seen:
            seen.add(k)
            uniq.append(p)
    return uniq


# ====================================================================== views
@dataclass(frozen=True)
class OrbitViews:
    """`count` cameras per mesh on its bounding sphere (centre of the bounding box,
    radius half its diagonal), looking at the centre.

    View k has azimuth ``azimuth0 + 360 * k / count`` degrees and elevation
    ``elevations[k % len(elevations)]``; the eye is ``distance`` bounding radii
    from the centre; near/far are set from the radius (Camera.orbit's defaults).
    """

    count: int = 8
    elevations: tuple = (25.0,)
    distance: float = 2.5
    fov_y_deg: float = 50.0
    azimuth0: float = 35.0

    def __post_init__(self):
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise ValueError(f"orbit view count must be a positive integer, got {self.count!r}")
        els = tuple(float(e) for e in (self.elevations if isinstance(self.elevations, Iterable) else [self.elevations]))
        if not els or not all(math.isfinite(e) and -90.0 <= e <= 90.0 for e in els):
            raise ValueError(f"orbit elevations must be degrees in [-90, 90], got {self.elevations!r}")
        object.__setattr__(self, "elevations", els)
        if not (math.isfinite(self.distance) and self.distance > 1.0):
            raise ValueError(f"orbit distance must be > 1 bounding radius, got {self.distance!r}")

    def specs(self) -> list[dict]:
        return [
            {
                "kind": "orbit",
                "azimuth": self.azimuth0 + 360.0 * k / self.count,
                "elevation": self.elevations[k % len(self.elevations)],
                "distance": float(self.distance),
                "fov_y_deg": float(self.fov_y_deg),
            }
            for k in range(self.count)
        ]


def load_camera_list(path) -> list[dict]:
    """View specs from a JSON file: a list (or {"cameras": [...]}) of objects, each either

    * absolute: {"eye": [x, y, z], "target": [..], "up"?: [..], "fov_y_deg"?, "near"?, "far"?}
    * orbit, relative to each mesh's bounding sphere:
      {"azimuth": deg, "elevation": deg, "distance"?: radii (2.5), "fov_y_deg"? (50)}

    "width"/"height" may be given per camera; otherwise the batch's size is used.
    """
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    if isinstance(data, dict):
        data = data.get("cameras")
    if not isinstance(data, list) or not data:
        raise ValueError(f"camera list {path}: expected a non-empty JSON list of cameras (or {{'cameras': [...]}})")
    specs = []
    for i, c in enumerate(data):
        if not isinstance(c, dict):
            raise ValueError(f"camera list {path}: entry {i} is not an object")
        if "eye" in c:
            specs.append({"kind": "absolute", **c})
        elif "azimuth" in c and "elevation" in c:
            specs.append({"kind": "orbit", "distance": 2.5, "fov_y_deg": 50.0, **c})
        else:
            raise ValueError(
                f"camera list {path}: entry {i} needs 'eye' (absolute) or 'azimuth' and 'elevation' (orbit)"
            )
    return specs


def _view_specs(views) -> list[dict]:
    if isinstance(views, OrbitViews):
        return views.specs()
    if isinstance(views, int) and not isinstance(views, bool):
        return OrbitViews(views).specs()
    if isinstance(views, (str, os.PathLike)):
        return load_camera_list(views)
    if isinstance(views, Sequence):
        out = []
        for v in views:
            if isinstance(v, Camera):
                out.append({"kind": "absolute", **camera_dict(v)})
            elif isinstance(v, dict):
                out.append(
                    dict(v)
                    if "kind" in v
                    else (
                        {"kind": "absolute", **v}
                        if "eye" in v
                        else {"kind": "orbit", "distance": 2.5, "fov_y_deg": 50.0, **v}
                    )
                )
            else:
                raise ValueError(f"a view must be a Camera or a dict, got {type(v).__name__}")
        if not out:
            raise ValueError("no views given")
        return out
    raise ValueError(
        f"views must be OrbitViews, an int (orbit count), a camera list file or a list of cameras, got {views!r}"
    )


def camera_dict(c: Camera) -> dict:
    return {
        "eye": list(c.eye),
        "target": list(c.target),
        "up": list(c.up),
        "fov_y_deg": c.fov_y_deg,
        "near": c.near,
        "far": c.far,
        "width": c.width,
        "height": c.height,
    }


def resolve_camera(spec: dict, bounds, width: int, height: int) -> Camera:
    """The Camera of a view spec for a mesh with AABB `bounds` (2, 3)."""
    w, h = int(spec.get("width", width)), int(spec.get("height", height))
    if spec["kind"] == "orbit":
        lo, hi = np.asarray(bounds, np.float64)
        center = (lo + hi) / 2
        radius = float(np.linalg.norm(hi - lo) / 2) or 1.0
        return Camera.orbit(
            center,
            float(spec["distance"]) * radius,
            float(spec["azimuth"]),
            float(spec["elevation"]),
            fov_y_deg=float(spec.get("fov_y_deg", 50.0)),
            width=w,
            height=h,
        )
    kw = {k: spec[k] for k in ("eye", "target", "up", "fov_y_deg", "near", "far") if k in spec}
    return Camera(width=w, height=h, **kw)


# ====================================================================== plan
@dataclass(frozen=True)
class BatchConfig:
    """What every item shares (picklable: goes to Dask workers)."""

    out_dir: str
    settings: Settings = field(default_factory=Settings)
    width: int = 256
    height: int = 256
    png: bool = True
    png_bits: int = 8
    npy: bool = False
    gbuffer: bool = False

    def __post_init__(self):
        if self.png_bits not in (8, 16):
            raise ValueError(f"png_bits must be 8 or 16, got {self.png_bits!r}")
        if not (self.png or self.npy):
            raise ValueError("choose at least one AO output: png and/or npy")
        for n in ("width", "height"):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_SIDE:
                raise ValueError(f"{n} must be an integer in [1, {MAX_SIDE}], got {v!r}")

    def output_names(self, item_id: str) -> dict:
        d = {}
        if self.png:
            d["png"] = f"{item_id}.png"
        if self.npy:
            d["npy"] = f"{item_id}.npy"
        if self.gbuffer:
            d["gbuffer"] = f"{item_id}.gbuffer.npy"
        return d


@dataclass(frozen=True)
class Item:
    id: str
    mesh: str
    mesh_index: int
    view_index: int
    view: dict
    outputs: dict  # kind -> file name relative to out_dir
    key: str


@dataclass
class MeshJob:
    mesh: str
    mesh_index: int
    items: list


def _safe_stem(path: str) -> str:
    base = os.path.basename(path)
    for ext in MESH_EXTENSIONS:
        if base.lower().endswith(ext):
            base = base[: -len(ext)]
            break
    return re.sub(r"[^A-Za-z0-9._-]+", "_", base) or "mesh"


def _mesh_stamp(mesh: str):
    """(size, mtime in ns) of a mesh file, so an edited mesh is rendered again on resume."""
    try:
        st = os.stat(mesh)
        return [st.st_size, st.st_mtime_ns]
    except OSError:
        return None  # unreadable: the item fails and is recorded as such


def _item_key(mesh: str, view: dict, cfg: BatchConfig, outputs: dict) -> str:
    blob = json.dumps(
        {
            "mesh": os.path.abspath(mesh),
            "stamp": _mesh_stamp(mesh),
            "view": view,
            "size": [cfg.width, cfg.height],
            "settings": asdict(cfg.settings),
            "outputs": sorted(outputs),
            "bits": cfg.png_bits,
        },
        sort_keys=True,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def plan(meshes: list[str], view_specs: list[dict], cfg: BatchConfig) -> list[MeshJob]:
    """One MeshJob per mesh, each with one Item per view.  Item ids are
    ``<mesh stem>_v<view:03d>``; a stem used twice gets ``-<mesh index>``."""
    stems = [_safe_stem(m) for m in meshes]
    counts: dict = {}
    for s in stems:
        counts[s] = counts.get(s, 0) + 1
    jobs = []
    for mi, (m, s) in enumerate(zip(meshes, stems, strict=False)):
        stem = s if counts[s] == 1 else f"{s}-{mi}"
        items = []
        for vi, v in enumerate(view_specs):
            iid = f"{stem}_v{vi:03d}"
            outs = cfg.output_names(iid)
            items.append(Item(iid, m, mi, vi, v, outs, _item_key(m, v, cfg, outs)))
        jobs.append(MeshJob(m, mi, items))
    return jobs


# ====================================================================== manifest
def read_manifest(path: str) -> dict:
    """id -> latest record.  Lines that do not parse (a torn tail) are dropped."""
    recs: dict = {}
    if not os.path.exists(path):
        return recs
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if not line.endswith("\n"):
                break  # torn last line of a killed run
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(r, dict) and "id" in r:
                recs.pop(r["id"], None)
                recs[r["id"]] = r
    return recs


def write_manifest_atomic(path: str, records: Iterable[dict]) -> None:
    write_text(path, "".join(json.dumps(r) + "\n" for r in records), fsync=True)


def item_complete(item: Item, rec: dict | None, out_dir: str) -> bool:
    """True when the manifest says ok for this exact item and all its files exist."""
    if not rec or rec.get("status") != "ok" or rec.get("key") != item.key:
        return False
    if rec.get("outputs") != item.outputs:
        return False
    return all(
        os.path.isfile(os.path.join(out_dir, f)) and os.path.getsize(os.path.join(out_dir, f)) > 0
        for f in item.outputs.values()
    )


def _clean_temporaries(out_dir: str) -> int:
    n = 0
    for f in os.listdir(out_dir):
        if is_temporary(f):
            try:
                os.remove(os.path.join(out_dir, f))
                n += 1
            except OSError:
                pass
    return n


# ====================================================================== work units
def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _base_record(item: Item, cfg: BatchConfig) -> dict:
    return {
        "id": item.id,
        "mesh": item.mesh,
        "mesh_index": item.mesh_index,
        "view_index": item.view_index,
        "view_spec": item.view,
        "view": None,
        "outputs": {},
        "settings": asdict(cfg.settings),
        "times_ms": None,
        "render_ms": None,
        "load_ms": None,
        "write_ms": None,
        "status": "failed",
        "error": None,
        "worker": _worker_name(),
        "key": item.key,
    }


def _err(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


def load_mesh(path: str):
    """Read and validate a mesh (TriangleSoup); raises ValueError for bad files."""
    from ..scene import to_soup

    return to_soup(path)  # raises ValueError for empty or invalid meshes


def _submit_one(renderer, gmesh, bounds, item: Item, cfg: BatchConfig):
    """Queue one item on the GPU: (camera, PendingRender) or raises."""
    cam = resolve_camera(item.view, bounds, cfg.width, cfg.height)
    return cam, renderer.submit(gmesh, cam, cfg.settings, intermediates=cfg.gbuffer)


def _collect_one(cam, pending, cfg: BatchConfig):
    """Read a queued item back: (camera, times, wall ms, arrays dict) or raises."""
    res = pending.result()
    arrays = {"ao": res.ao}
    if cfg.gbuffer:
        arrays["gbuffer"] = res.gbuffer
    times = {k: float(v) for k, v in res.times_ms.items()} if res.times_ms else None
    return cam, times, float(res.wall_ms), arrays


def _render_one(renderer, gmesh, bounds, item: Item, cfg: BatchConfig):
    """Render one item at once: (camera, times, wall ms, arrays dict) or raises."""
    return _collect_one(*_submit_one(renderer, gmesh, bounds, item, cfg), cfg)


def _write_outputs(item: Item, arrays: dict, cfg: BatchConfig) -> None:
    from ..files import write_npy, write_png  # atomic: temporary file, then rename

    for kind, name in item.outputs.items():
        path = os.path.join(cfg.out_dir, name)
        if kind == "png":
            write_png(path, arrays["ao"], cfg.png_bits)
        elif kind == "npy":
            write_npy(path, np.ascontiguousarray(arrays["ao"], np.float32))
        elif kind == "gbuffer":
            write_npy(path, np.ascontiguousarray(arrays["gbuffer"], np.float32))


def _finish_record(rec, item, cam, times, render_ms, arrays, cfg, load_ms) -> dict:
    t0 = time.perf_counter()
    try:
        _write_outputs(item, arrays, cfg)
        rec.update(status="ok", outputs=dict(item.outputs), error=None)
    except Exception as e:  # a full disk, a permission problem...
        rec.update(status="failed", error=f"writing outputs: {_err(e)}")
    rec.update(
        view=camera_dict(cam),
        times_ms=times,
        render_ms=render_ms,
        load_ms=load_ms,
        write_ms=(time.perf_counter() - t0) * 1e3,
    )
    return rec


# ---- Dask: one task per mesh, a Renderer per worker process
_WORKER = {"renderer": None, "lock": threading.Lock()}


def worker_renderer():
    """This process's Renderer, created on first use (each Dask worker holds one device)."""
    if _WORKER["renderer"] is None:
        from ..gpu import Renderer

        _WORKER["renderer"] = Renderer()
    return _WORKER["renderer"]


def run_mesh_job(job: MeshJob, cfg: BatchConfig) -> list[dict]:
    """Load, render and write every item of one mesh; returns the manifest records.
    Runs in a Dask worker (or anywhere); never raises for a bad mesh or item."""
    t0 = time.perf_counter()
    try:
        soup = load_mesh(job.mesh)
        load_ms, load_err = (time.perf_counter() - t0) * 1e3, None
    except Exception as e:
        soup, load_ms, load_err = None, (time.perf_counter() - t0) * 1e3, e
    recs = []
    with _WORKER["lock"]:  # a Renderer is not safe to share between threads
        r = worker_renderer() if soup is not None else None
        gm = None
        if soup is not None:
            try:
                gm = r.upload(soup)
            except Exception as e:
                load_err = e
        for item in job.items:
            rec = _base_record(item, cfg)
            rec["load_ms"] = load_ms
            if load_err is not None:
                rec["error"] = f"loading mesh: {_err(load_err)}"
                recs.append(rec)
                continue
            try:
                cam, times, rms, arrays = _render_one(r, gm, gm.bounds, item, cfg)
            except Exception as e:
                rec["error"] = f"rendering: {_err(e)}"
                recs.append(rec)
                continue
            recs.append(_finish_record(rec, item, cam, times, rms, arrays, cfg, load_ms))
    return recs


# ====================================================================== progress
class Progress:
    """tqdm bar (items/s, ETA) when the stream is a terminal; plain log lines
    otherwise; nothing when quiet."""

    def __init__(self, total: int, quiet: bool = False, stream=None, desc: str = "batch"):
        self.total, self.quiet, self.desc = total, quiet, desc
        self.stream = stream or sys.stdout
        self.n = self.failed = 0
        self.t0 = time.perf_counter()
        self._last = 0.0
        self.bar = None
        if not quiet and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="item", file=self.stream, dynamic_ncols=True)

    def log(self, msg: str):
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.write(msg, file=self.stream)
        else:
            print(msg, file=self.stream, flush=True)

    def update(self, ok: bool):
        self.n += 1
        self.failed += not ok
        if self.bar is not None:
            self.bar.update(1)
            if self.failed:
                self.bar.set_postfix(failed=self.failed, refresh=False)
        elif not self.quiet:
            now = time.perf_counter()
            if self.n == self.total or now - self._last >= 5.0 or self.n % max(1, self.total // 10) == 0:
                self._last = now
                el = now - self.t0
                rate = self.n / el if el > 0 else float("nan")
                eta = (self.total - self.n) / rate if rate > 0 else float("nan")
                print(
                    f"{self.desc}: {self.n}/{self.total} items ({100 * self.n / max(self.total, 1):.0f}%), "
                    f"{rate:.2f} items/s, ETA {eta:.0f} s, {self.failed} failed",
                    file=self.stream,
                    flush=True,
                )

    def close(self):
        if self.bar is not None:
            self.bar.close()


# ====================================================================== the run
class _ManifestWriter:
    def __init__(self, path: str):
        self.fh = open(path, "a", encoding="utf-8")

    def append(self, rec: dict):
        # One write per line, flushed: a kill leaves at most one torn line, dropped on resume.
        self.fh.write(json.dumps(rec) + "\n")
        self.fh.flush()

    def close(self):
        try:
            self.fh.flush()
            os.fsync(self.fh.fileno())
        finally:
            self.fh.close()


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
) -> dict:
    """Render AO for every (mesh, view) of a batch; see the module docstring.

    inputs: folder / glob / list file / mesh path, or a list of these (`collect_inputs`).
    views: OrbitViews, an int (that many orbit views), a camera list JSON path, or a
      list of Camera / view dicts.
    out_dir: output folder (created); holds the files, manifest.jsonl and summary.json.
    renderer: the Renderer to use (default: the process-wide one); ignored with dask.
    dask: None (local), a distributed.Client, a scheduler address, or "local:N".
    throttle_s: pause after each rendered item (demos and tests of interruption).

    Returns the summary dict: total, skipped, rendered, ok, failed, failed_items
    (first 20 ids with errors), manifest, wall_s, items_per_s (rendered items over
    the wall time of this run), adapter, interrupted.
    Raises KeyboardInterrupt after recording what finished when interrupted.
    """
    t_start = time.perf_counter()
    cfg = BatchConfig(
        os.fspath(out_dir),
        settings or Settings(),
        int(width),
        int(height),
        bool(png),
        int(png_bits),
        bool(npy),
        bool(gbuffer),
    )
    meshes = collect_inputs(inputs, recursive=recursive)
    if not meshes:
        raise ValueError(f"no mesh files found in {inputs!r}")
    specs = _view_specs(views)
    jobs = plan(meshes, specs, cfg)
    os.makedirs(cfg.out_dir, exist_ok=True)
    mpath = os.path.join(cfg.out_dir, MANIFEST)
    _clean_temporaries(cfg.out_dir)
    old = read_manifest(mpath)
    all_items = [it for j in jobs for it in j.items]
    done = {it.id for it in all_items if resume and item_complete(it, old.get(it.id), cfg.out_dir)}
    todo_jobs = [MeshJob(j.mesh, j.mesh_index, [it for it in j.items if it.id not in done]) for j in jobs]
    todo_jobs = [j for j in todo_jobs if j.items]
    n_todo = sum(len(j.items) for j in todo_jobs)
    # Compact: drop torn lines and superseded records (other runs' ids are kept).
    write_manifest_atomic(mpath, old.values())

    prog = Progress(n_todo, quiet=quiet, stream=progress_stream)
    prog.log(
        f"batch: {len(meshes)} meshes x {len(specs)} views = {len(all_items)} items; "
        f"{len(done)} already complete, {n_todo} to render -> {cfg.out_dir}"
    )
    new: dict = {}
    interrupted = False
    adapter = None
    mw = _ManifestWriter(mpath)

    def record(rec):
        mw.append(rec)
        new[rec["id"]] = rec
        prog.update(rec["status"] == "ok")

    try:
        if n_todo == 0:
            pass
        elif dask is not None:
            adapter = _run_dask(todo_jobs, cfg, dask, record)
        else:
            if renderer is None:
                from ..gpu import default_renderer

                renderer = default_renderer()
            adapter = renderer.adapter_info
            _run_local(todo_jobs, cfg, renderer, record, throttle_s, queue_size)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        mw.close()
        prog.close()
        final = dict(old)
        final.update(new)
        order = {it.id: i for i, it in enumerate(all_items)}
        recs = sorted(final.values(), key=lambda r: (order.get(r["id"], len(order)), r["id"]))
        write_manifest_atomic(mpath, recs)

    cur = [final.get(it.id) for it in all_items]
    failed = [r for r in cur if r is not None and r.get("status") != "ok"]
    ok = sum(1 for r in cur if r is not None and r.get("status") == "ok")
    wall = time.perf_counter() - t_start
    summary = {
        "total": len(all_items),
        "skipped": len(done),
        "rendered": len(new),
        "ok": ok,
        "failed": len(failed),
        "missing": sum(1 for r in cur if r is None),
        "failed_items": [{"id": r["id"], "mesh": r["mesh"], "error": r["error"]} for r in failed[:20]],
        "manifest": mpath,
        "out_dir": cfg.out_dir,
        "wall_s": wall,
        "items_per_s": len(new) / wall if wall > 0 else None,
        "adapter": {k: (adapter or {}).get(k) for k in ("device", "adapter_type", "backend_type")} if adapter else None,
        "interrupted": interrupted,
    }
    write_text(os.path.join(cfg.out_dir, SUMMARY), json.dumps(summary, indent=1))
    if interrupted:
        raise KeyboardInterrupt(summary)
    return summary


_DONE = object()


def _run_local(jobs, cfg, renderer, record, throttle_s, queue_size):
    stop = threading.Event()
    load_q: queue.Queue = queue.Queue(maxsize=2)
    write_q: queue.Queue = queue.Queue(maxsize=max(1, queue_size))
    errors: list = []

    def put(q, x):
        while not stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return True
            except queue.Full:
                pass
        return False

    def loader():
        try:
            for job in jobs:
                t0 = time.perf_counter()
                try:
                    soup, err = load_mesh(job.mesh), None
                except Exception as e:
                    soup, err = None, e
                if not put(load_q, (job, soup, err, (time.perf_counter() - t0) * 1e3)):
                    return
        except BaseException as e:  # pragma: no cover - a bug, surfaced in the main thread
            errors.append(e)
        finally:
            put(load_q, _DONE)

    def writer():
        while True:
            x = write_q.get()
            if x is _DONE:
                return
            try:
                rec, item, payload = x
                if payload is not None:
                    cam, times, rms, arrays, load_ms = payload
                    rec = _finish_record(rec, item, cam, times, rms, arrays, cfg, load_ms)
                record(rec)
            except BaseException as e:
                errors.append(e)
                stop.set()
                return

    pending = []  # at most one item queued on the GPU and not read back yet

    def flush_pending():
        for rec, item, cam, pend, load_ms in pending:
            try:
                _, times, rms, arrays = _collect_one(cam, pend, cfg)
            except Exception as e:
                rec["error"] = f"rendering: {_err(e)}"
                put(write_q, (rec, item, None))
                continue
            put(write_q, (rec, item, (cam, times, rms, arrays, load_ms)))
        pending.clear()

    lt = threading.Thread(target=loader, name="hbao-batch-loader", daemon=True)
    wt = threading.Thread(target=writer, name="hbao-batch-writer", daemon=True)
    lt.start()
    wt.start()
    try:
        while not stop.is_set():
            try:
                x = load_q.get(timeout=0.2)
            except queue.Empty:
                continue
            if x is _DONE:
                break
            job, soup, err, load_ms = x
            gm = None
            if err is None:
                try:
                    gm = renderer.upload(soup)
                except Exception as e:
                    err = e
            for item in job.items:
                if stop.is_set():
                    break
                rec = _base_record(item, cfg)
                rec["load_ms"] = load_ms
                if err is not None:
                    rec["error"] = f"loading mesh: {_err(err)}"
                    put(write_q, (rec, item, None))
                    continue
                try:
                    cam, pend = _submit_one(renderer, gm, gm.bounds, item, cfg)
                except Exception as e:
                    rec["error"] = f"rendering: {_err(e)}"
                    put(write_q, (rec, item, None))
                    continue
                # The GPU now works on this item while the previous one is read back.
                flush_pending()
                pending[:] = [(rec, item, cam, pend, load_ms)]
                if throttle_s > 0:
                    time.sleep(throttle_s)
            del gm
    finally:
        flush_pending()  # the last queued item (also when interrupted: it is already rendered)
        # Let the writer finish what was rendered (those items then count as done),
        # unless it died; then stop the loader.
        if wt.is_alive():
            while True:
                try:
                    write_q.put(_DONE, timeout=0.1)
                    break
                except queue.Full:
                    if not wt.is_alive():
                        break
            wt.join()
        stop.set()
        lt.join(timeout=5)
    if errors:
        raise errors[0]


def _run_dask(jobs, cfg, dask, record):
    from distributed import Client, as_completed

    own = None
    client = dask
    if isinstance(dask, str):
        if dask.startswith("local"):
            from distributed import LocalCluster

            n = int(dask.split(":", 1)[1]) if ":" in dask else 2
            own = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(own)
        else:
            client = Client(dask)
            own = client
    try:
        futs = [
            client.submit(
                run_mesh_job, j, cfg, pure=False, key=f"hbao-mesh-{j.mesh_index}-{os.getpid()}-{time.time_ns()}"
            )
            for j in jobs
        ]
        adapter = None
        try:
            for fut in as_completed(futs):
                try:
                    recs = fut.result()
                except Exception as e:  # the worker died or the task raised
                    job = jobs[futs.index(fut)]
                    recs = []
                    for it in job.items:
                        rec = _base_record(it, cfg)
                        rec.update(error=f"dask task: {_err(e)}", worker=None)
                        recs.append(rec)
                for r in recs:
                    record(r)
            try:
                adapter = client.submit(_worker_adapter, pure=False).result()
            except Exception:
                adapter = None
        except KeyboardInterrupt:
            client.cancel(futs)
            raise
        return adapter
    finally:
        if own is not None:
            client.close()
            if own is not client:
                own.close()


def _worker_adapter():
    return worker_renderer().adapter_info
