"""The plan of a batch: one MeshJob per mesh, one Item per (mesh, view), each with
a stable, unique output id."""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass, field

from ..camera import MAX_SIDE
from ..checks import boolean, integer
from ..settings import Settings
from .inputs import MESH_EXTENSIONS
from .manifest import item_key, key_parts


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
    contact_sheet: bool = True  # contact sheets and index.html at the end of a run (`sheet`)

    def __post_init__(self):
        if not isinstance(self.settings, Settings):
            raise TypeError(f"settings must be a Settings, got {type(self.settings).__name__}")
        for n in ("width", "height"):
            object.__setattr__(self, n, integer(n, getattr(self, n), 1, MAX_SIDE))
        for n in ("png", "npy", "gbuffer", "contact_sheet"):
            object.__setattr__(self, n, boolean(n, getattr(self, n)))
        bits = integer("png_bits", self.png_bits)
        if bits not in (8, 16):
            raise ValueError(f"png_bits must be 8 or 16, got {bits!r}")
        object.__setattr__(self, "png_bits", bits)
        if not (self.png or self.npy):
            raise ValueError("choose at least one AO output: png and/or npy")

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


_KEEP = re.compile(r"[A-Za-z0-9._-]")
# The longest mesh id: with "_v000" and ".gbuffer.npy", and an atomic write's temporary
# suffix (".tmp<pid>-<thread id>.npy", up to 32 characters), a name stays far below the
# 255 bytes most file systems allow (ids are ASCII: characters are bytes).
MAX_ID_LENGTH = 160


def mesh_id(name: str) -> str:
    """The output id of a mesh from its name (path relative to its input root), mesh
    extension dropped.  Injective: letters, digits and ``._-`` are kept, a path
    separator becomes ``+``, any other character (``+`` and ``~`` included) becomes
    ``~`` and the hex of its UTF-8 bytes -- so ``a/x``, ``a_x`` and ``a+x`` stay
    apart (test_mesh_ids_are_injective).

    An id longer than MAX_ID_LENGTH characters (30 CJK characters make 270) is cut to
    that length, its last 18 characters ``~~`` and 16 hex digits of the SHA-256 of the
    whole id, so every output name fits a file system's 255-byte name limit and ids stay
    injective: ``~~`` never occurs in an id that was not cut (a ``~`` is always followed
    by two hex digits there), and cut ids differ in their hash
    (tests/cpu/test_reliability_26.py::test_long_names_give_short_injective_ids)."""
    full = _full_id(_strip_extension(name))
    if len(full) <= MAX_ID_LENGTH:
        return full
    return full[: MAX_ID_LENGTH - 18] + "~~" + hashlib.sha256(full.encode("ascii")).hexdigest()[:16]


def _strip_extension(name: str) -> str:
    for ext in MESH_EXTENSIONS:
        if name.lower().endswith(ext) and len(name) > len(ext):
            return name[: -len(ext)]
    return name


def _full_id(name: str) -> str:
    parts = [p for p in re.split(r"[/" + re.escape(os.sep) + r"]", name) if p not in ("", ".")]
    return "+".join("".join(c if _KEEP.match(c) else _hex(c) for c in p) for p in parts) or "mesh"


def _hex(c: str) -> str:
    return "".join(f"~{b:02x}" for b in c.encode("utf-8", "surrogateescape"))


def _same_id(first: tuple, m, mid: str) -> str:
    """The message for two meshes with one id, with advice that works for the case:
    names that differ only in their extension (m.obj and m.stl, which no folder or list
    file tells apart: test_extension_only_clash_gets_advice_that_works) or one name
    reached from two roots (a/x.obj and b/x.obj given directly)."""
    m0, name0 = first
    head = f"meshes {m0!r} and {m!r} would both write outputs named {mid!r}_v*"
    if os.path.basename(os.fspath(m0)) != os.path.basename(os.fspath(m)):
        return (
            f"{head}: their names differ only in the extension, which an id leaves out; rename one of them "
            "(e.g. to a name with '_' and its format in it) or move one into a subfolder of its own and give "
            "the folder with --recursive (recursive=True)"
        )
    return (
        f"{head} (an id comes from the mesh's path relative to the folder, glob or list file it was found in, "
        "or its file name when given directly): give their common parent folder (with --recursive) or a list "
        "file in that folder"
    )


def plan(meshes, view_specs: list[dict], cfg: BatchConfig) -> list[MeshJob]:
    """One MeshJob per mesh, each with one Item per view, id ``<mesh id>_v<view:03d>``.

    meshes: (path, name) pairs from `collect_named_inputs`, or paths (named by their
    file name).  Two meshes with one id are refused before anything is rendered: one
    would overwrite the other (test_duplicate_ids_are_refused)."""
    named = [(m, os.path.basename(m)) if isinstance(m, (str, os.PathLike)) else tuple(m) for m in meshes]
    owner: dict = {}
    for m, name in named:
        mid = mesh_id(name)
        if mid in owner:
            raise ValueError(_same_id(owner[mid], m, mid))
        owner[mid] = (m, name)
    jobs = []
    views_json = [json.dumps(v, sort_keys=True) for v in view_specs]  # once, not once a mesh
    for mi, (m, name) in enumerate(named):
        stem = mesh_id(name)
        shared = key_parts(m, cfg)  # once a mesh: the same key as item_key alone
        items = []
        for vi, v in enumerate(view_specs):
            iid = f"{stem}_v{vi:03d}"
            outs = cfg.output_names(iid)
            items.append(Item(iid, m, mi, vi, v, outs, item_key(m, v, cfg, outs, shared, views_json[vi])))
        jobs.append(MeshJob(m, mi, items))
    return jobs
