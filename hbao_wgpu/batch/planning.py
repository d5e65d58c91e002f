"""The plan of a batch: one MeshJob per mesh, one Item per (mesh, view), each with
a stable, unique output id."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

from ..camera import MAX_SIDE
from ..checks import boolean, integer
from ..settings import Settings
from .inputs import MESH_EXTENSIONS
from .manifest import item_key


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


def mesh_id(name: str) -> str:
    """The output id of a mesh from its name (path relative to its input root), mesh
    extension dropped.  Injective: letters, digits and ``._-`` are kept, a path
    separator becomes ``+``, any other character (``+`` and ``~`` included) becomes
    ``~`` and the hex of its UTF-8 bytes -- so ``a/x``, ``a_x`` and ``a+x`` stay
    apart (test_mesh_ids_are_injective)."""
    for ext in MESH_EXTENSIONS:
        if name.lower().endswith(ext) and len(name) > len(ext):
            name = name[: -len(ext)]
            break
    parts = [p for p in re.split(r"[/" + re.escape(os.sep) + r"]", name) if p not in ("", ".")]
    return "+".join("".join(c if _KEEP.match(c) else _hex(c) for c in p) for p in parts) or "mesh"


def _hex(c: str) -> str:
    return "".join(f"~{b:02x}" for b in c.encode("utf-8", "surrogateescape"))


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
            raise ValueError(
                f"meshes {owner[mid]!r} and {m!r} would both write outputs named {mid!r}_v* (an id comes from "
                "the mesh's path relative to the folder, glob or list file it was found in, or its file name "
                "when given directly): give their common parent folder (with --recursive) or a list file"
            )
        owner[mid] = m
    jobs = []
    for mi, (m, name) in enumerate(named):
        stem = mesh_id(name)
        items = []
        for vi, v in enumerate(view_specs):
            iid = f"{stem}_v{vi:03d}"
            outs = cfg.output_names(iid)
            items.append(Item(iid, m, mi, vi, v, outs, item_key(m, v, cfg, outs)))
        jobs.append(MeshJob(m, mi, items))
    return jobs
