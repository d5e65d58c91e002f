"""Meshes in: anything trimesh loads, flattened to one world-space triangle list.

Also the built-in demo scene: objects resting on a floor in a corner of two
walls, built from trimesh primitives.
"""

from __future__ import annotations

import numbers
import os
import stat
from dataclasses import dataclass
from typing import cast

import numpy as np
import trimesh

from .camera import Camera
from .files import regular_file

FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class TriangleSoup:
    """World-space geometry ready for upload, validated when constructed.

    vertices: (N, 3) real numbers, finite and within float32 range; stored as float64,
    so world coordinates keep their precision until the upload makes them relative
    to the mesh's own origin (tests/gpu/test_hard_cases.py, the world-offset cases).
    faces: (M, 3) integer indices into vertices, each in [0, N), M >= 1; stored as uint32.
    part_ranges: per-part face ranges of the flattened input (one part per mesh given),
    for frustum culling: ((first_face, face_count), ...) in order, together covering
    every face; empty = one part, everything.
    bounds: (2, 3) float64 axis-aligned box (min, max).

    A wrong type raises TypeError, a bad value ValueError (tests/cpu/test_inputs.py).
    """

    vertices: np.ndarray
    faces: np.ndarray
    part_ranges: tuple = ()

    def __post_init__(self):
        v = _real_array("vertices", self.vertices)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"TriangleSoup vertices must have shape (N, 3), got {v.shape}")
        bad = ~np.isfinite(v).all(axis=1)
        if bad.any():
            raise ValueError(
                f"TriangleSoup vertices must be finite: {int(bad.sum())} of {len(v)} have NaN or Inf "
                f"coordinates (first: vertex {int(np.argmax(bad))})"
            )
        if len(v) and np.abs(v).max() > FLOAT32_MAX:
            raise ValueError(
                f"TriangleSoup vertex coordinates must lie within float32 range (|x| <= {FLOAT32_MAX:.4g}), "
                f"got {np.abs(v).max():.4g}"
            )
        f = _index_array(self.faces, len(v))
        object.__setattr__(self, "vertices", np.ascontiguousarray(v, np.float64))
        object.__setattr__(self, "faces", np.ascontiguousarray(f, np.uint32))
        object.__setattr__(self, "part_ranges", _part_ranges(self.part_ranges, len(f)))

    @property
    def bounds(self) -> np.ndarray:
        return np.stack([self.vertices.min(0), self.vertices.max(0)]).astype(np.float64)

    @property
    def parts(self) -> list:
        """[(first_face, face_count, bounds (2, 3) float64), ...]: each part's faces and
        the axis-aligned box of the vertices those faces use."""
        ranges = self.part_ranges or ((0, len(self.faces)),)
        out = []
        for first, count in ranges:
            v = self.vertices[self.faces[first : first + count].reshape(-1)]
            out.append((int(first), int(count), np.stack([v.min(0), v.max(0)]).astype(np.float64)))
        return out


def _array(what: str, a) -> np.ndarray:
    try:
        return np.asarray(a)
    except ValueError as e:  # ragged nested lists
        raise ValueError(f"TriangleSoup {what} must be a rectangular array, got {type(a).__name__}: {e}") from None


def _real_array(what: str, a) -> np.ndarray:
    arr = _array(what, a)
    if arr.dtype == np.bool_ or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(f"TriangleSoup {what} must be an array of real numbers, got dtype {arr.dtype}")
    return arr


def _index_array(faces, n_vertices: int) -> np.ndarray:
    f = _array("faces", faces)
    if f.dtype == np.bool_ or not np.issubdtype(f.dtype, np.integer):
        raise TypeError(f"TriangleSoup faces must be an array of integer vertex indices, got dtype {f.dtype}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(
            f"TriangleSoup faces must have shape (M, 3), one row of 3 vertex indices a triangle, got {f.shape}"
        )
    if len(f) == 0:
        raise ValueError("TriangleSoup faces must hold at least one triangle, got none (the mesh is empty)")
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= n_vertices:
        raise ValueError(
            f"TriangleSoup faces must be vertex indices in [0, {n_vertices}) ({n_vertices} vertices), "
            f"got indices in [{lo}, {hi}]"
        )
    return f


def _part_ranges(ranges, n_faces: int) -> tuple:
    if not isinstance(ranges, (tuple, list)):
        raise TypeError(
            f"TriangleSoup part_ranges must be a tuple of (first_face, face_count), got {type(ranges).__name__}"
        )
    out, nxt = [], 0
    for r in ranges:
        if (
            not isinstance(r, (tuple, list))
            or len(r) != 2
            or not all(isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_)) for x in r)
        ):
            raise TypeError(
                f"TriangleSoup part_ranges entries must be (first_face, face_count) integer pairs, got {r!r}"
            )
        first, count = int(r[0]), int(r[1])
        if first != nxt or count < 1:
            raise ValueError(
                f"TriangleSoup part_ranges must be consecutive (first_face, face_count >= 1) ranges starting at 0, "
                f"got {tuple(ranges)!r}"
            )
        out.append((first, count))
        nxt = first + count
    if out and nxt != n_faces:
        raise ValueError(f"TriangleSoup part_ranges must cover all {n_faces} faces, they cover {nxt}")
    return tuple(out)


def _as_trimesh(obj) -> trimesh.Trimesh:
    return _concatenate(_as_parts(obj))


def _concatenate(parts: list) -> trimesh.Trimesh:
    """One Trimesh of the parts (trimesh types its result as any Geometry)."""
    return parts[0] if len(parts) == 1 else cast(trimesh.Trimesh, trimesh.util.concatenate(parts))


def _as_parts(obj) -> list:
    """`obj` as a list of world-space Trimesh parts (one per mesh given), in the order
    trimesh.util.concatenate stacks their faces."""
    if isinstance(obj, TriangleSoup):
        return [trimesh.Trimesh(obj.vertices, obj.faces, process=False)]
    if isinstance(obj, (str, os.PathLike)):
        return _load_file(os.fspath(obj))
    if isinstance(obj, trimesh.Scene):
        geoms = scene_parts(obj)
        if not geoms:
            raise ValueError("the scene holds no triangle meshes (points or lines only, or empty)")
        return geoms
    if isinstance(obj, trimesh.Trimesh):
        return [obj]
    if isinstance(obj, (list, tuple)):
        if not obj:
            raise ValueError("an empty list of meshes was given; pass at least one mesh")
        return [part for o in obj for part in _as_parts(o)]
    raise ValueError(
        f"cannot use {type(obj).__name__} as a mesh: pass a trimesh.Trimesh, a trimesh.Scene, "
        "a file path trimesh can load (OBJ, PLY, STL, GLB, ...), or a list of these"
    )


def _load_file(path: str) -> list:
    """The world-space Trimesh parts of a mesh file, each checked as a TriangleSoup
    would check it, so a bad file's message names the file (tests/cpu/test_inputs.py)."""
    size = regular_file(path, "mesh file").st_size
    kind = os.path.splitext(path)[1].lstrip(".").upper() or "mesh"
    check_mesh_file_size(path, size)
    if kind == "GLB":
        check_glb_chunks(path, size)
    try:
        # Garbage data make NumPy warn (or raise, under np.seterr) while trimesh parses;
        # the parts are checked below, so the message is the same in every error state
        # (tests/cpu/test_inputs.py::test_garbled_stl_reports_the_mesh_not_the_camera).
        with np.errstate(all="ignore"):
            resolver = _BoundedResolver(path, max(0, _max_mesh_bytes(path) - size))
            loaded = trimesh.load(path, process=False, resolver=resolver)
    except MemoryError:  # not "not a valid file": the file may be fine and the memory short
        raise MemoryError(f"out of memory loading mesh file {path} ({size:,} bytes)") from None
    except ImportError:
        # trimesh sniffs a text encoding with an optional module it may lack: what it
        # reads is binary garbage, not text of the format the extension names.
        raise ValueError(f"could not load mesh file {path}: not a valid {kind} file") from None
    except Exception as e:  # trimesh raises many types for bad files
        raise ValueError(f"could not load mesh file {path}: not a valid {kind} file ({e})") from None
    try:
        parts = _as_parts(loaded) if isinstance(loaded, (trimesh.Scene, trimesh.Trimesh)) else None
        if parts is None:
            raise ValueError(f"it holds {type(loaded).__name__}, not triangles")
        for p in parts:
            if len(p.faces):
                TriangleSoup(p.vertices, p.faces)
        if not any(len(p.faces) for p in parts):
            raise ValueError("it holds no triangles (the mesh is empty)")
    except (TypeError, ValueError) as e:
        raise ValueError(f"mesh file {path}: {e}") from None
    return parts


def _max_mesh_bytes(path: str) -> int:
    from .bounds import max_mesh_file_bytes

    return max_mesh_file_bytes(path)


class _BoundedResolver(trimesh.resolvers.FilePathResolver):
    """What a mesh file reads besides itself (a glTF's buffers, an OBJ's materials and
    textures): only regular files inside its folder (symlinks resolved, whatever the
    trimesh version), together at most `budget` bytes, so a buffer named after a FIFO
    in the folder is not waited on and a huge one is not read
    (tests/cpu/test_reliability_26.py::test_mesh_assets_are_bounded)."""

    def __init__(self, path: str, budget: int):
        super().__init__(path)
        self.root = os.path.realpath(self.parent)
        self.budget = budget

    def get(self, name: str) -> bytes:
        name = str(name)
        for candidate in (name.strip(), name.strip().lstrip("/"), os.path.split(name)[-1]):
            full = os.path.realpath(os.path.join(self.root, candidate))
            if os.path.commonpath([self.root, full]) != self.root or not os.path.exists(full):
                continue
            st = os.stat(full)
            if not stat.S_ISREG(st.st_mode):
                raise ValueError(f"{self.file_name} refers to {name!r}, which is not a regular file")
            with open(full, "rb") as f:
                data = f.read(self.budget + 1) if st.st_size <= self.budget else b""
            if max(st.st_size, len(data)) > self.budget:
                raise ValueError(
                    f"{self.file_name} refers to {name!r} of {st.st_size:,} bytes, more than the {self.budget:,} "
                    "left of what the file may read (hbao_wgpu.bounds: mesh_parse_bytes)"
                )
            self.budget -= len(data)
            return data
        raise FileNotFoundError(f"{name} (inside {self.root})")


def check_glb_chunks(path: str, size: int, max_chunks: int = 1024) -> None:
    """ValueError naming the file when a GLB's chunks (after the 12-byte header: a length
    and a type of 4 bytes each, then the data) declare more bytes than the file holds:
    trimesh reads each chunk with one read(length), which asks for the whole declared
    length at once (a 40-byte GLB declaring a 4 GB JSON chunk was "out of memory" under
    an address-space limit: tests/cpu/test_reliability_26.py::test_glb_chunk_beyond_the_file_is_invalid).
    The first `max_chunks` chunks are checked (a GLB has two)."""
    with open(path, "rb") as f:
        head = f.read(12)
        if len(head) < 12 or head[:4] != b"glTF":
            return  # trimesh's own error ("incorrect header on GLB file")
        offset = 12
        for _ in range(max_chunks):
            if offset + 8 > size:
                return
            f.seek(offset)
            length = int.from_bytes(f.read(8)[:4], "little")
            if length > size - offset - 8:
                raise ValueError(
                    f"could not load mesh file {path}: not a valid GLB file (the chunk at byte {offset} declares "
                    f"{length:,} bytes; the file holds {size:,})"
                )
            offset += 8 + length


def check_mesh_file_size(path: str, size: int) -> None:
    """ValueError before parsing when a mesh file is larger than its format may be
    (hbao_wgpu.bounds.max_mesh_file_bytes: the bound mesh_parse_bytes over the format's
    measured memory per byte of file), so a file does not exhaust memory being parsed (a
    2 GB zero-filled OBJ took 4.25 GB and 40 s: tests/cpu/test_reliability_26.py)."""
    from .bounds import MESH_MEMORY_FACTORS, limit, max_mesh_file_bytes, mesh_format, where

    cap = max_mesh_file_bytes(path)
    if size > cap:
        fmt = mesh_format(path)
        factor = MESH_MEMORY_FACTORS.get(fmt, max(MESH_MEMORY_FACTORS.values()))
        raise ValueError(
            f"mesh file {path} is too large to parse: {size:,} bytes of {fmt.upper()}, more than the "
            f"{cap:,} bytes allowed for that format (parsing it may take up to {factor} bytes of memory per byte "
            f"of file, and the bound mesh_parse_bytes is {limit('mesh_parse_bytes'):,}: {where('mesh_parse_bytes')}); "
            "raise the bound for a file you trust, or convert the mesh to binary PLY or STL"
        )


def scene_parts(scene: trimesh.Scene) -> list:
    """Every Trimesh of `scene` moved to its instance position, in Scene.dump()'s order
    and with its transforms, in time linear in the number of nodes: one walk from the
    base frame multiplies each child's edge matrix onto its parent's world matrix.
    (Scene.dump() asks the graph for each node's path anew, which grows like depth^4
    on a deep chain: tests/cpu/test_inputs.py::test_deep_gltf_hierarchy_loads_fast.)"""
    graph = scene.graph
    forest = graph.transforms
    children = forest.children
    edges = forest.edge_data
    world = {graph.base_frame: np.eye(4)}
    stack = [graph.base_frame]
    while stack:
        node = stack.pop()
        for child in children.get(node, ()):
            if child in world:  # a cycle cannot happen in trimesh's forest; guard the walk anyway
                continue
            m = edges.get((node, child), {}).get("matrix")
            world[child] = world[node] if m is None else world[node] @ m
            stack.append(child)
    out = []
    for node in graph.nodes_geometry:
        name = forest.node_data[node]["geometry"]
        geom = scene.geometry.get(name)
        if not isinstance(geom, trimesh.Trimesh) or node not in world:
            continue
        m = world[node]
        if graph.repair_rigid is not None:
            m = trimesh.scene.transforms.fix_rigid(m, max_deviance=graph.repair_rigid)
        part = geom.copy()
        part.apply_transform(m)
        part.metadata["name"], part.metadata["node"] = name, node
        out.append(part)
    return out


def to_soup(obj) -> TriangleSoup:
    """Flatten `obj` (Trimesh, Scene, path, list, TriangleSoup) to world-space triangles.

    Raises ValueError for empty geometry, non-finite vertices or bad indices (the
    checks are TriangleSoup's), naming the file for a mesh file.
    """
    if isinstance(obj, TriangleSoup):
        return obj
    parts = _as_parts(obj)
    m = _concatenate(parts)
    counts = np.array([len(p.faces) for p in parts])
    ranges = tuple((int(a), int(n)) for a, n in zip(np.cumsum(counts) - counts, counts, strict=True) if n > 0)
    if counts.sum() != len(m.faces):  # concatenate dropped or merged something: one part
        ranges = ()
    try:
        return TriangleSoup(m.vertices, m.faces, ranges)
    except ValueError as e:  # a Trimesh's arrays are float64 and int64: no TypeError here
        raise ValueError(f"the mesh is not valid: {e}") from None


def demo_scene() -> trimesh.Trimesh:
    """The built-in demo: a sphere, a box, a torus-like ring and a cylinder on a floor
    in the corner of two walls (about 4 x 4 units, floor at y = 0)."""
    parts = []
    floor = trimesh.creation.box(extents=(4.0, 0.1, 4.0))
    floor.apply_translation((0.0, -0.05, 0.0))
    parts.append(floor)
    back = trimesh.creation.box(extents=(4.0, 2.0, 0.1))
    back.apply_translation((0.0, 1.0, -2.05))
    parts.append(back)
    left = trimesh.creation.box(extents=(0.1, 2.0, 4.0))
    left.apply_translation((-2.05, 1.0, 0.0))
    parts.append(left)
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    sphere.apply_translation((-0.6, 0.5, -0.4))
    parts.append(sphere)
    box = trimesh.creation.box(extents=(0.6, 0.6, 0.6))
    box.apply_transform(trimesh.transformations.rotation_matrix(0.5, (0, 1, 0)))
    box.apply_translation((0.7, 0.3, -0.9))
    parts.append(box)
    cyl = trimesh.creation.cylinder(radius=0.2, height=1.2, sections=24)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    cyl.apply_translation((-1.5, 0.6, -1.5))
    parts.append(cyl)
    ring = trimesh.creation.annulus(r_min=0.15, r_max=0.35, height=0.2, sections=24)
    ring.apply_translation((0.6, 0.1, 0.5))
    parts.append(ring)
    return _concatenate(parts)


def demo_camera(width: int = 512, height: int = 512) -> Camera:
    """The camera the demo scene is shown with."""
    return Camera(
        eye=(2.6, 2.2, 3.0), target=(-0.3, 0.4, -0.6), fov_y_deg=50.0, near=0.1, far=20.0, width=width, height=height
    )
