"""Scene files: a small declarative TOML file naming meshes, cameras and effects.

    resolution = [640, 480]            # [width, height] pixels, every camera
    output = "renders/{camera}.png"    # relative to this file; {camera} = camera name

    [settings]                         # any hbao_wgpu.Settings field
    blur = "bilateral"
    radius = 0.4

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

`load_scene(path)` validates everything before any GPU work: unknown keys and bad
values raise ValueError naming the key with its table path and what is allowed.
`render_scene(scene)` renders one PNG per camera.  The format is documented in
docs/effects.md.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, fields

import numpy as np
import trimesh

from .camera import MAX_SIDE, Camera
from .settings import Settings

TOP_KEYS = ("resolution", "output", "settings", "mesh", "camera")
TRANSFORM_KEYS = ("translate", "rotate_deg", "scale")
# primitive -> {key: (kind, default, doc)}
PRIMITIVES = {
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
    "name": "a unique name (string), used in {camera} of the output",
    "eye": "camera position [x, y, z]",
    "target": "point looked at [x, y, z] (default [0, 0, 0])",
    "up": "up vector [x, y, z] (default [0, 1, 0])",
    "fov_y_deg": "vertical field of view, degrees (default 50)",
    "near": "near clip distance (default 0.1)",
    "far": "far clip distance (default 100)",
    "resolution": "[width, height] for this camera (default: the file's resolution)",
}
DEFAULT_RESOLUTION = (512, 512)


@dataclass
class SceneFile:
    """A loaded, validated scene file."""

    path: str
    meshes: list  # world-space trimesh.Trimesh parts, one per [[mesh]]
    cameras: list  # [(name, Camera), ...]
    settings: Settings
    outputs: list  # output PNG path per camera, absolute
    settings_table: dict  # the [settings] table as given (for CLI overrides)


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


def _mesh(t, i, path) -> trimesh.Trimesh:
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
        from .scene import _as_trimesh

        mesh = _as_trimesh(full).copy()
    else:
        name = t["primitive"]
        if name not in PRIMITIVES:
            raise ValueError(f"{at}.primitive must be one of {', '.join(PRIMITIVES)}, got {name!r}")
        _check_keys(t, ("primitive",) + tuple(PRIMITIVES[name]) + TRANSFORM_KEYS, at)
        mesh = _primitive(name, t, at)
    mesh.apply_transform(_transform(t, at))
    return mesh


def _camera(t, i, path, resolution):
    at = _where(path, f"[[camera]] #{i + 1}")
    _check_keys(t, tuple(CAMERA_KEYS), at)
    name = t.get("name", f"camera{i + 1}")
    if not isinstance(name, str) or not name or any(c in name for c in "/\\{}"):
        raise ValueError(f"{at}.name must be a non-empty string without / \\ {{ }}, got {name!r}")
    if "eye" not in t:
        raise ValueError(f"{at}.eye is required: {CAMERA_KEYS['eye']}")
    w, h = _resolution(t["resolution"], f"{at}.resolution") if "resolution" in t else resolution
    kw = dict(
        eye=_vec(t["eye"], 3, f"{at}.eye"),
        target=_vec(t.get("target", [0, 0, 0]), 3, f"{at}.target"),
        up=_vec(t.get("up", [0, 1, 0]), 3, f"{at}.up"),
        fov_y_deg=_num(t.get("fov_y_deg", 50.0), f"{at}.fov_y_deg"),
        near=_num(t.get("near", 0.1), f"{at}.near"),
        far=_num(t.get("far", 100.0), f"{at}.far"),
    )
    try:
        return name, Camera(width=w, height=h, **kw)
    except ValueError as e:
        raise ValueError(f"{at} ({name}): {e}") from None


def settings_from_table(table, at="[settings]") -> Settings:
    allowed = [f.name for f in fields(Settings)]
    _check_keys(table, allowed, at)
    try:
        return Settings(**table)
    except ValueError as e:
        raise ValueError(f"{at}: {e}") from None


def load_scene(path) -> SceneFile:
    """Parse and validate a TOML scene file; meshes are built (and files loaded) here."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ValueError(f"scene file not found: {path}")
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{os.path.basename(path)}: not valid TOML: {e}") from None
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
    parts = [_mesh(t, i, path) for i, t in enumerate(meshes)]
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
    if not isinstance(out, str) or not out.lower().endswith(".png"):
        raise ValueError(
            f"{_where(path, 'output')} must be a path ending in .png (may contain {{camera}}), got {out!r}"
        )
    outputs = [output_path(out, n, len(cameras), os.path.dirname(os.path.abspath(path))) for n in names]
    return SceneFile(os.path.abspath(path), parts, cameras, settings, outputs, dict(table))


def output_path(pattern: str, camera: str, n_cameras: int, base: str) -> str:
    """The PNG path of one camera: {camera} substituted; with several cameras and no
    {camera} in the pattern, '_<camera>' goes before '.png'.  Relative to `base`."""
    if "{camera}" in pattern:
        p = pattern.replace("{camera}", camera)
    elif n_cameras > 1:
        p = pattern[:-4] + f"_{camera}.png"
    else:
        p = pattern
    return os.path.join(base, p)


def render_scene(scene: SceneFile, renderer=None, settings: Settings | None = None, write: bool = True):
    """Render every camera of `scene` (settings: override the file's); writes one PNG
    per camera when `write`.  Returns [(camera name, png path, AOResult), ...]."""
    from .cli import write_png
    from .gpu import default_renderer

    r = renderer or default_renderer()
    s = settings or scene.settings
    out = []
    for (name, cam), png in zip(scene.cameras, scene.outputs, strict=False):
        res = r.render(scene.meshes, cam, s)
        if write:
            os.makedirs(os.path.dirname(png) or ".", exist_ok=True)
            write_png(png, res.ao)
        out.append((name, png, res))
    return out
