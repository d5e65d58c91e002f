"""Bounds on what an input can make the program read or build (docs/limits.md).

Every file or description that may come from someone else -- a scene file, a camera
list, a batch's list file, a mesh file -- is read only up to a size, and what it asks
to be built (a scene file's triangles) only up to a count, checked before the work
starts, so that no input blocks, exhausts memory or runs for hours.  Each bound is a
setting with a default that a machine of 24 GB survives:

    name                 default     environment variable           what it bounds
    scene_file_bytes     1 MiB       HBAO_MAX_SCENE_FILE_BYTES      a scene file (.toml)
    camera_list_bytes    16 MiB      HBAO_MAX_CAMERA_LIST_BYTES     a batch camera list (.json)
    list_file_bytes      64 MiB      HBAO_MAX_LIST_FILE_BYTES       a batch input list file
    json_depth           32          HBAO_MAX_JSON_DEPTH            nesting of a camera list
    scene_triangles      10,000,000  HBAO_MAX_SCENE_TRIANGLES       triangles a scene file builds or loads
    batch_items          5,000,000   HBAO_MAX_BATCH_ITEMS           (mesh, view) items a batch plans
    mesh_parse_bytes     8 GiB       HBAO_MAX_MESH_PARSE_BYTES      memory parsing one mesh file may take
    loader_memory_bytes  16 GiB      HBAO_MAX_LOADER_MEMORY_BYTES   a batch loader process's address space

A mesh file is refused before it is parsed when its size times its format's memory
factor (`MESH_MEMORY_FACTORS`: the most memory per byte of file that trimesh was
measured to take on a hostile file of that format) exceeds ``mesh_parse_bytes``:
with the default, binary PLY up to 1.6 GiB, binary STL 1.3 GiB, OBJ 341 MiB, ASCII PLY
128 MiB, OFF 171 MiB (`max_mesh_file_bytes`).

Set a bound for the process with the environment variable (the command line, Dask
workers) or, in Python, ``hbao_wgpu.bounds.LIMITS[name] = value`` (the environment
variable, when set, wins).  Tests: tests/cpu/test_reliability_26.py.
"""

from __future__ import annotations

import os

MiB, GiB = 1 << 20, 1 << 30

LIMITS: dict[str, int] = {
    "scene_file_bytes": 1 * MiB,
    "camera_list_bytes": 16 * MiB,
    "list_file_bytes": 64 * MiB,
    "json_depth": 32,
    "scene_triangles": 10_000_000,
    "batch_items": 5_000_000,  # about 0.75 KB of plan each: 3.7 GB
    "mesh_parse_bytes": 8 * GiB,
    "loader_memory_bytes": 16 * GiB,
}

# Peak memory of trimesh's parse per byte of file, measured on the worst files found
# for each format (short lines of text: 'f 1 2 3' OBJ faces, '3 0 1 2' OFF and ASCII
# PLY faces) with a margin; binary STL and PLY of ordinary meshes take 4-5.
MESH_MEMORY_FACTORS = {
    "obj": 24,
    "off": 48,
    "ply-ascii": 64,
    "ply": 5,
    "stl-ascii": 12,
    "stl": 6,
    "glb": 32,
    "gltf": 32,
}
DEFAULT_MEMORY_FACTOR = 64  # a format not in the table: the worst one measured


def env_name(name: str) -> str:
    return "HBAO_MAX_" + name.upper()


def limit(name: str) -> int:
    """The bound `name` now: its environment variable if set, else LIMITS[name]."""
    if name not in LIMITS:
        raise KeyError(f"no bound named {name!r}; bounds: {', '.join(LIMITS)}")
    env = env_name(name)
    text = os.environ.get(env)
    if text is None or not text.strip():
        return int(LIMITS[name])
    try:
        v = int(float(text))
    except (ValueError, OverflowError):  # 'inf' parses as a float and overflows int()
        raise ValueError(f"environment variable {env} must be a positive integer, got {text!r}") from None
    if v < 1:
        raise ValueError(f"environment variable {env} must be a positive integer, got {text!r}")
    return v


def where(name: str) -> str:
    """Where bound `name` is set, for messages."""
    return f"the bound {name}: environment variable {env_name(name)} or hbao_wgpu.bounds.LIMITS[{name!r}]"


def mesh_format(path: str) -> str:
    """The key of a mesh file's format in MESH_MEMORY_FACTORS: its extension, with PLY
    and STL told apart as ASCII or binary from their first bytes."""
    ext = os.path.splitext(path)[1].lstrip(".").lower()
    if ext not in ("ply", "stl"):
        return ext
    try:
        with open(path, "rb") as f:
            head = f.read(512)
            size = os.fstat(f.fileno()).st_size
    except OSError:
        return ext
    if ext == "ply":
        return "ply-ascii" if b"format ascii" in head.split(b"end_header")[0] else "ply"
    # binary STL: an 80-byte header, a face count n and 50 bytes a face
    n = int.from_bytes(head[80:84], "little") if len(head) >= 84 else -1
    return "stl" if size == 84 + 50 * n else "stl-ascii"


def max_mesh_file_bytes(path: str) -> int:
    """The largest file of `path`'s format that may be parsed (mesh_parse_bytes / factor)."""
    return limit("mesh_parse_bytes") // MESH_MEMORY_FACTORS.get(mesh_format(path), DEFAULT_MEMORY_FACTOR)
