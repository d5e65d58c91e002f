"""Scene files: a small declarative TOML file naming meshes, cameras and effects.

    resolution = [640, 480]            # [width, height] pixels, every camera
    output = "renders/{camera}.png"    # inside this file's folder; {camera} = camera name

    [settings]                         # any hbao_wgpu.Settings field
    blur = "bilateral"
    radius = 0.4                       # view units; none: 0.5 of the scene's size (docs)

    [[mesh]]                           # a built-in primitive ...
    primitive = "box"
    size = [4.0, 0.1, 4.0]
    translate = [0.0, -0.05, 0.0]

    [[mesh]]                           # ... or a file trimesh loads, relative to this file
    file = "ring.obj"
    rotate_deg = [0.0, 30.0, 0.0]      # about x, then y, then z (degrees)
    scale = 0.5                        # one factor or [sx, sy, sz]

    [[camera]]
    name = "front"
    eye = [2.6, 2.2, 3.0]
    target = [-0.3, 0.4, -0.6]
    # fov_y_deg = 50, or intrinsics = {fx, fy, cx, cy, convention}, or ortho = {half_height}

`load_scene(path)` validates everything before any GPU work: unknown keys and bad
values raise ValueError naming the key with its table path and what is allowed.
A scene file may come from someone else: it is read only if it is a regular file of
at most 1 MiB, and its outputs must stay inside its folder (symlinks resolved) and
never overwrite what it reads.  `render_scene(scene)` renders one PNG per camera.
The format is documented in docs/scenefile.md.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import trimesh

from .bounds import limit, where
from .camera import MAX_SIDE
from .camera_input import PROJECTION_KEYS, make_camera, one_projection, parse_intrinsics, parse_ortho
from .files import check_extension, check_outputs, confined, naming, regular_file, write_png
from .framing import frame_bounds, radius_defaults, resolve_radius
from .settings import Settings

TOP_KEYS = ("resolution", "output", "settings", "mesh", "camera")
TRANSFORM_KEYS = ("translate", "rotate_deg", "scale")
# primitive -> {key: (kind, default, doc)}
PRIMITIVES: dict[str, dict[str, tuple[str, Any, str]]] = {
    "box": {"size": ("vec3+", (1.0, 1.0, 1.0), "edge lengths x, y, z")},
    "sphere": {"radius": ("num+", 0.5, "radius"), "subdivisions": ("int", 3, "icosphere subdivisions, 0..6")},
    "cylinder": {
        "radius": ("num+", 0.5, "radius"),
        "height": ("num+", 1.0, "height along y"),
        "sections": ("int", 32, "segments around, 3..512"),
    },
    "plane": {"size": ("vec2+", (1.0, 1.0), "extent x, z of a quad at y = 0 facing +y")},
}
INT_RANGES = {"subdivisions": (0, 6), "sections": (3, 512)}
CAMERA_KEYS = {
    "name": "a unique name, used in {camera} of the output: 1-64 letters, digits, '_', '-', '.', "
    "starting with a letter or digit",
    "eye": "camera position [x, y, z]",
    "target": "point looked at [x, y, z] (default [0, 0, 0])",
    "up": "up vector [x, y, z] (default [0, 1, 0])",
    "fov_y_deg": "vertical field of view, degrees (default 50)",
    "intrinsics": "instead of fov_y_deg: {fx, fy, cx, cy} in pixels, convention = 'opencv' (default) or 'opengl'",
    "ortho": "instead of fov_y_deg: orthographic, {half_width, half_height} world units (one or both)",
    "near": "near clip distance (default 0.1)",
    "far": "far clip distance (default 100)",
    "resolution": "[width, height] for this camera (default: the file's resolution)",
}
DEFAULT_RESOLUTION = (512, 512)
# A camera name becomes part of a file name: no separators, no '.' or '..', no braces
# (tests/integration/test_scenefile.py::test_camera_names_are_safe_file_names).
CAMERA_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
MAX_SCENE_BYTES = 1 << 20  # the default of the bound scene_file_bytes (hbao_wgpu.bounds)


@dataclass
class SceneFile:
    """A loaded, validated scene file."""

    path: str
    meshes: list  # world-space trimesh.Trimesh parts, one per [[mesh]]
    cameras: list  # [(name, Camera), ...]
    settings: Settings
    outputs: list  # output PNG path per camera, absolute
    settings_table: dict  # the [settings] table as given (for CLI overrides)
    sources: list = field(default_factory=list)  # [(what, path), ...]: the scene file and every mesh file it reads


def _where(path, table):
    return f"{os.path.basename(path)}: {table}"


def _num(v, at, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{at} must be a finite number{' > 0' if positive else ''}, got {v!r}")
    if positive and not v > 0:
        raise ValueError(f"{at} must be a finite number > 0, got {v!r}")
    return float(v)


def _vec(v, n, at, positive=False):
    what = f"a list of {n} finite numbers{' > 0' if positive else ''}"
    if not isinstance(v, list) or len(v) != n:
        raise ValueError(f"{at} must be {what}, got {v!r}")
    try:
        return tuple(_num(x, at, positive) for x in v)
    except ValueError:
        raise ValueError(f"{at} must be {what}, got {v!r}") from None


def _resolution(v, at):
    if (
        not isinstance(v, list)
        or len(v) != 2
        or any(isinstance(x, bool) or not isinstance(x, int) or not 1 <= x <= MAX_SIDE for x in v)
    ):
        raise ValueError(f"{at} must be [width, height], two integers in [1, {MAX_SIDE}], got {v!r}")
    return int(v[0]), int(v[1])


def _check_keys(table, allowed, at):
    if not isinstance(table, dict):
        raise ValueError(f"{at} must be a table, got {table!r}")
    for k in table:
        if k not in allowed:
            raise ValueError(f"{at}.{k}: unknown key; allowed: {', '.join(allowed)}")


def _transform(t, at) -> np.ndarray:
    """4x4 matrix: scale, then rotate about x, y, z (degrees), then translate."""
    m = np.eye(4)
    if "scale" in t:
        s = t["scale"]
        sv = (_num(s, f"{at}.scale", True),) * 3 if not isinstance(s, list) else _vec(s, 3, f"{at}.scale", True)
        m = np.diag([*sv, 1.0]) @ m
    if "rotate_deg" in t:
        r = _vec(t["rotate_deg"], 3, f"{at}.rotate_deg")
        for angle, axis in zip(r, np.eye(3), strict=False):
            m = trimesh.transformations.rotation_matrix(math.radians(angle), axis) @ m
    if "translate" in t:
        m = trimesh.transformations.translation_matrix(_vec(t["translate"], 3, f"{at}.translate")) @ m
    return m


def _primitive(name, t, at) -> trimesh.Trimesh:
    val = _primitive_values(name, t, at)
    if name == "box":
        return trimesh.creation.box(extents=val["size"])
    if name == "sphere":
        return trimesh.creation.icosphere(subdivisions=val["subdivisions"], radius=val["radius"])
    if name == "cylinder":
        c = trimesh.creation.cylinder(radius=val["radius"], height=val["height"], sections=val["sections"])
        c.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, (1, 0, 0)))  # axis z -> y
        return c
    sx, sz = val["size"]
    v = np.array([[-sx / 2, 0, -sz / 2], [sx / 2, 0, -sz / 2], [sx / 2, 0, sz / 2], [-sx / 2, 0, sz / 2]])
    return trimesh.Trimesh(v, [[0, 2, 1], [0, 3, 2]], process=False)


def _primitive_values(name, t, at) -> dict:
    """The checked parameters of primitive `name` in table `t`, defaults filled in."""
    spec = PRIMITIVES[name]
    val = {}
    for key, (kind, default, _doc) in spec.items():
        v = t.get(key, default)
        k_at = f"{at}.{key}"
        if kind == "vec3+":
            val[key] = _vec(list(v), 3, k_at, True) if isinstance(v, tuple) else _vec(v, 3, k_at, True)
        elif kind == "vec2+":
            val[key] = _vec(list(v), 2, k_at, True) if isinstance(v, tuple) else _vec(v, 2, k_at, True)
        elif kind == "num+":
            val[key] = _num(v, k_at, True)
        else:
            lo, hi = INT_RANGES[key]
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{k_at} must be an integer in [{lo}, {hi}], got {v!r}")
            val[key] = v
    return val


def _primitive_triangles(name, t) -> int:
    """How many triangles primitive `name` of table `t` (checked) will have: what
    trimesh.creation builds (test_scene_geometry_is_bounded_before_it_is_built)."""
    if name == "sphere":
        return 20 * 4 ** t.get("subdivisions", PRIMITIVES["sphere"]["subdivisions"][1])
    if name == "cylinder":
        return 4 * t.get("sections", PRIMITIVES["cylinder"]["sections"][1])
    return {"box": 12, "plane": 2}[name]


def _mesh_table(t, i, path) -> tuple[str, str, np.ndarray, int]:
    """Check a [[mesh]] table without building anything: (where, kind, transform,
    triangles) with kind 'file' or 'primitive' and triangles the primitive's count (0
    for a file: known once it is loaded)."""
    at = _where(path, f"[[mesh]] #{i + 1}")
    if not isinstance(t, dict):
        raise ValueError(f"{at} must be a table, got {t!r}")
    if ("file" in t) == ("primitive" in t):
        raise ValueError(
            f"{at}: give exactly one of 'file' (a mesh file path) or 'primitive' (one of {', '.join(PRIMITIVES)})"
        )
    if "file" in t:
        _check_keys(t, ("file",) + TRANSFORM_KEYS, at)
        f = t["file"]
        if not isinstance(f, str) or not f:
            raise ValueError(f"{at}.file must be a mesh file path (string), got {f!r}")
        full = os.path.join(os.path.dirname(os.path.abspath(path)), f)
        if not os.path.exists(full):
            raise ValueError(f"{at}.file: mesh file not found: {full} (paths are relative to the scene file)")
        return at, "file", _transform(t, at), 0
    name = t["primitive"]
    if not isinstance(name, str) or name not in PRIMITIVES:  # a list is unhashable: a TypeError otherwise
        raise ValueError(f"{at}.primitive must be one of {', '.join(PRIMITIVES)}, got {name!r}")
    _check_keys(t, ("primitive",) + tuple(PRIMITIVES[name]) + TRANSFORM_KEYS, at)
    _primitive_values(name, t, at)
    return at, "primitive", _transform(t, at), _primitive_triangles(name, t)


def _too_much(path, what: str, n: int, cap: int) -> ValueError:
    return ValueError(
        f"{_where(path, '[[mesh]]')}: {what} {n:,} triangles, more than the limit of {cap:,} for a scene file "
        f"({where('scene_triangles')}; docs/scenefile.md): use fewer or coarser meshes (sphere subdivisions, "
        "cylinder sections), or raise the limit for a file you trust"
    )


def _build_meshes(tables: list, path: str) -> list:
    """The world-space parts of a scene file's [[mesh]] tables, within the bound
    scene_triangles: every table is checked and the primitives' triangles counted before
    anything is built; files are loaded once each (a file named by many tables is
    copied) and counted as they load.  Each part's coordinates must stay within float32
    range after its transform (a scale of 1e300 is an error naming the file and mesh)."""
    cap = limit("scene_triangles")
    checked = [_mesh_table(t, i, path) for i, t in enumerate(tables)]
    total = sum(n for *_, n in checked)
    if total > cap:
        raise _too_much(path, "its primitives would make", total, cap)
    from .scene import FLOAT32_MAX, _as_trimesh

    loaded: dict = {}
    parts = []
    for t, (at, kind, matrix, _n) in zip(tables, checked, strict=True):
        if kind == "file":
            full = os.path.realpath(os.path.join(os.path.dirname(os.path.abspath(path)), t["file"]))
            if full not in loaded:
                try:
                    loaded[full] = _as_trimesh(full)
                except ValueError as e:
                    raise ValueError(f"{at}.file: {e}") from None
            mesh = loaded[full].copy()
            total += len(mesh.faces)
            if total > cap:
                raise _too_much(path, f"with {t['file']} ({at}) its meshes hold", total, cap)
        else:
            mesh = _primitive(t["primitive"], t, at)
        with np.errstate(over="ignore", invalid="ignore"):
            mesh.apply_transform(matrix)
            big = float(np.abs(mesh.vertices).max()) if len(mesh.vertices) else 0.0
        if not big <= FLOAT32_MAX:
            what = f"mesh file {t['file']}" if kind == "file" else f"primitive {t['primitive']}"
            raise ValueError(
                f"{at} ({what}): its transform puts vertices at |x| = {big:.4g}, beyond float32 range "
                f"(|x| <= {FLOAT32_MAX:.4g}); use a smaller scale or translate"
            )
        parts.append(mesh)
    return parts


def _camera(t, i, path, resolution):
    at = _where(path, f"[[camera]] #{i + 1}")
    _check_keys(t, tuple(CAMERA_KEYS), at)
    name = t.get("name", f"camera{i + 1}")
    if not isinstance(name, str) or not CAMERA_NAME.fullmatch(name):
        raise ValueError(f"{at}.name must be {CAMERA_KEYS['name'].split(': ', 1)[1]}, got {name!r}")
    if "eye" not in t:
        raise ValueError(f"{at}.eye is required: {CAMERA_KEYS['eye']}")
    w, h = _resolution(t["resolution"], f"{at}.resolution") if "resolution" in t else resolution
    pose = dict(
        eye=_vec(t["eye"], 3, f"{at}.eye"),
        target=_vec(t.get("target", [0, 0, 0]), 3, f"{at}.target"),
        up=_vec(t.get("up", [0, 1, 0]), 3, f"{at}.up"),
        near=_num(t.get("near", 0.1), f"{at}.near"),
        far=_num(t.get("far", 100.0), f"{at}.far"),
    )
    try:
        proj = _projection(t, f"{at} ({name})")
        return name, make_camera(w, h, **pose, **proj)
    except (TypeError, ValueError) as e:  # a scene file's content: every mistake is a ValueError
        msg = str(e)
        raise ValueError(msg if msg.startswith(at) else f"{at} ({name}): {msg}") from None


def _projection(t, at) -> dict:
    """The camera's projection keyword for `make_camera`: fov_y_deg (default 50), or
    an intrinsics or ortho table (test_scenefile.py::test_camera_projections)."""
    one_projection({k: k in t for k in PROJECTION_KEYS}, at)
    if "intrinsics" in t:
        return {"intrinsics": parse_intrinsics(t["intrinsics"], f"{at}.intrinsics")}
    if "ortho" in t:
        return {"ortho": parse_ortho(t["ortho"], f"{at}.ortho")}
    return {"fov_y_deg": _num(t.get("fov_y_deg", 50.0), f"{at}.fov_y_deg")}


def settings_from_table(table, at="[settings]") -> Settings:
    """The Settings of a [settings] table (with the command line's flags merged in):
    no radius means a 'scene' radius (framing.radius_defaults; docs/scenefile.md)."""
    allowed = [f.name for f in fields(Settings)]
    _check_keys(table, allowed, at)
    try:
        return Settings(**radius_defaults(table))
    except (TypeError, ValueError) as e:  # a wrong type is the file's mistake too: a ValueError naming it
        raise ValueError(f"{at}: {e}") from None


def load_scene(path) -> SceneFile:
    """Parse and validate a TOML scene file; meshes are built (and files loaded) here."""
    path = os.fspath(path)
    doc = _read_toml(path)
    _check_keys(doc, TOP_KEYS, _where(path, "(top level)"))
    res = _resolution(doc["resolution"], _where(path, "resolution")) if "resolution" in doc else DEFAULT_RESOLUTION
    table = doc.get("settings", {})
    settings = settings_from_table(table, _where(path, "[settings]"))
    meshes = doc.get("mesh", [])
    if not isinstance(meshes, list) or not meshes:
        raise ValueError(
            f"{_where(path, '[[mesh]]')}: at least one [[mesh]] table is required "
            f"(keys: file or primitive, {', '.join(TRANSFORM_KEYS)})"
        )
    parts = _build_meshes(meshes, path)
    cams = doc.get("camera", [])
    if not isinstance(cams, list) or not cams:
        raise ValueError(
            f"{_where(path, '[[camera]]')}: at least one [[camera]] table is required (keys: {', '.join(CAMERA_KEYS)})"
        )
    cameras = [_camera(t, i, path, res) for i, t in enumerate(cams)]
    names = [n for n, _ in cameras]
    if len(set(names)) != len(names):
        raise ValueError(f"{_where(path, '[[camera]]')}.name: camera names must be unique, got {names}")
    stem = os.path.splitext(os.path.basename(path))[0]
    out = doc.get("output", stem + "_{camera}.png")
    if not isinstance(out, str):
        raise ValueError(
            f"{_where(path, 'output')} must be a path ending in .png (may contain {{camera}}), got {out!r}"
        )
    base = os.path.dirname(os.path.abspath(path))
    sources = [("scene file", os.path.abspath(path))]
    sources += [("mesh file", os.path.join(base, t["file"])) for t in meshes if "file" in t]
    outputs = output_paths(out, names, base, _where(path, "output"), sources)
    return SceneFile(os.path.abspath(path), parts, cameras, settings, outputs, dict(table), sources)


def _read_toml(path: str) -> dict:
    """The parsed TOML of a regular file of at most the bound scene_file_bytes; every failure is a
    ValueError naming the file (tests/cpu/test_inputs.py::test_unreadable_scene_files_are_errors_naming_the_file)."""
    name = os.path.basename(path)
    size = regular_file(path, "scene file").st_size
    cap = limit("scene_file_bytes")
    with open(path, "rb") as f:
        data = f.read(cap + 1) if size <= cap else b""  # bounded even if the file grows after the stat
    if max(size, len(data)) > cap:
        raise ValueError(
            f"{name}: scene file too large ({max(size, len(data))} bytes); the limit is {_size_text(cap)} "
            f"({where('scene_file_bytes')})"
        )
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ValueError(
            f"{name}: not a UTF-8 text file (byte {e.start}: {e.reason}); scene files are UTF-8 TOML"
        ) from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{name}: not valid TOML: {e}") from None
    except RecursionError:
        raise ValueError(f"{name}: not a scene file: its values are nested too deeply to parse") from None


def _size_text(n: int) -> str:
    return f"{n >> 20} MiB" if n % (1 << 20) == 0 else f"{n} bytes"


def output_paths(pattern: str, names: list, root: str, what: str = "output", inputs=()) -> list:
    """The absolute PNG path of each camera in `names`: {camera} substituted; with
    several cameras and no {camera} in the pattern, '_<camera>' goes before '.png'.
    Each must lie inside `root` (symlinks resolved), and none may be one of `inputs`
    ([(what, path)]) or another's; ValueError naming `what` otherwise."""
    check_extension(what, pattern, ".png")
    out = []
    for n in names:
        if "{camera}" in pattern:
            p = pattern.replace("{camera}", n)
        elif len(names) > 1:
            p = pattern[:-4] + f"_{n}.png"
        else:
            p = pattern
        out.append(confined(p, root, what))
    check_outputs([(f"{what} of camera {n}", p) for n, p in zip(names, out, strict=True)], inputs)
    return out


def render_scene(scene: SceneFile, renderer=None, settings: Settings | None = None, write: bool = True):
    """Render every camera of `scene` (settings: override the file's); writes one PNG
    per camera when `write`.  Returns [(camera name, png path, AOResult), ...]."""
    from .gpu import default_renderer

    r = renderer or default_renderer()
    # A 'scene' radius is a fraction of the framed box of all the meshes, as in the CLI
    # (a floor much larger than the rest does not count: framing.frame_bounds).
    s = resolve_radius(settings or scene.settings, frame_bounds(scene.meshes))
    out = []
    for (name, cam), png in zip(scene.cameras, scene.outputs, strict=False):
        res = r.render(scene.meshes, cam, s)
        if write:
            try:
                write_png(png, res.ao)  # creates the folder
            except OSError as e:
                raise naming(png, e) from e
        out.append((name, png, res))
    return out
