"""What a batch renders: mesh paths (each with its name relative to its input root)
and view specs (orbit views around each mesh, or absolute cameras), validated once,
before any rendering."""

from __future__ import annotations

import glob as _glob
import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ..bounds import limit, where
from ..camera import MAX_SIDE, Camera
from ..camera_input import (
    PROJECTION_KEYS,
    make_camera,
    one_projection,
    orbit_ortho,
    parse_intrinsics,
    parse_ortho,
    projection_of,
)
from ..checks import integer, number
from ..files import nesting_depth, read_text
from ..framing import bounding_radius

MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")

ORBIT_KEYS = ("kind", "azimuth", "elevation", "distance", *PROJECTION_KEYS, "width", "height")
ABSOLUTE_KEYS = ("kind", "eye", "target", "up", *PROJECTION_KEYS, "near", "far", "width", "height")
ORBIT_DEFAULTS = {"distance": 2.5}
ORBIT_FOV = 50.0  # an orbit view's fov_y_deg when it gives no projection
POSE_KEYS = ("eye", "target", "up", "near", "far")


# ====================================================================== meshes
def collect_inputs(inputs, recursive: bool = False) -> list[str]:
    """Mesh paths from a folder, a glob, a list file (one path a line, '#' comments,
    relative to the list file), a single mesh file, or a sequence of these.

    Order: as given; folders and globs sorted.  Duplicates are dropped.  Paths that
    do not exist are kept (they are recorded as failed items, not silently lost).
    """
    return [p for p, _ in collect_named_inputs(inputs, recursive)]


def collect_named_inputs(inputs, recursive: bool = False) -> list[tuple[str, str]]:
    """`collect_inputs` with each path's *name*: its path relative to the root it was
    found under (the folder, the glob's fixed leading folders, the list file's folder;
    the file name for a mesh given directly).  Output ids are made from the name, so
    they do not depend on what else is in the input (test_ids_are_stable_and_unique)."""
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out: list[tuple[str, str]] = []
    for inp in inputs:
        out += _named_paths(os.fspath(inp), recursive)
    seen, uniq = set(), []
    for p, name in out:
        k = os.path.abspath(p)
        if k not in seen:
            seen.add(k)
            uniq.append((p, name))
    return uniq


def _named_paths(s: str, recursive: bool) -> list[tuple[str, str]]:
    if os.path.isdir(s):
        if recursive:
            found = [os.path.join(d, f) for d, _, fs in os.walk(s) for f in fs]
        else:
            found = [os.path.join(s, f) for f in os.listdir(s)]
        return [(p, os.path.relpath(p, s)) for p in sorted(found) if os.path.isfile(p) and _is_mesh(p)]
    if _glob.has_magic(s) and not os.path.exists(s):
        root = _glob_root(s)
        return [(p, os.path.relpath(p, root)) for p in _glob_files(s, root)]
    if _is_mesh(s):
        return [(s, os.path.basename(s))]
    if os.path.isfile(s):
        return _list_file(s)
    raise ValueError(
        f"input {s!r} is not a folder, a glob that matches files, a mesh file "
        f"({', '.join(MESH_EXTENSIONS)}) or a list file"
    )


def _glob_files(pattern: str, root: str) -> list[str]:
    """The files matching a glob, sorted.  '**' descends into folders, never through a
    symlink to one, as a folder input with --recursive (os.walk) does: glob.glob
    follows them, so two links to '.' in a folder made `in/**/*.obj` run for ever
    (tests/cpu/test_reliability_26.py::test_glob_does_not_follow_symlink_loops).
    Names starting with '.' match no wildcard, as in glob.glob."""
    if "**" not in pattern:
        return sorted(p for p in _glob.glob(pattern) if os.path.isfile(p))
    import pathlib

    rel_pattern = os.path.relpath(pattern, root)
    if os.path.basename(rel_pattern) == "**":  # pathlib's trailing '**' yields folders only
        rel_pattern = os.path.join(rel_pattern, "*")
    found = []
    for p in pathlib.Path(root).glob(rel_pattern):
        rel = p.relative_to(root).parts
        if not any(part.startswith(".") for part in rel) and p.is_file():
            found.append(str(p))
    return sorted(found)


def _is_mesh(p: str) -> bool:
    return p.lower().endswith(MESH_EXTENSIONS)


def _glob_root(pattern: str) -> str:
    """The leading folders of a glob that hold no wildcard."""
    head, parts = pattern, []
    while head and head != os.path.dirname(head):
        head, tail = os.path.split(head)
        parts.append(tail)
    fixed = [head] if head else []
    for part in reversed(parts):
        if _glob.has_magic(part):
            break
        fixed.append(part)
    return os.path.join(*fixed) if fixed else "."


def _list_file(s: str) -> list[tuple[str, str]]:
    """The meshes of a list file: a regular UTF-8 file of at most the bound
    list_file_bytes (64 MiB; hbao_wgpu.bounds), one path a line."""
    base = os.path.dirname(os.path.abspath(s))
    out = []
    text = read_text(s, "list file", limit("list_file_bytes"), where("list_file_bytes"))
    if "\0" in text:
        raise ValueError(f"list file {s} holds a NUL byte: not a list of paths (one mesh path a line)")
    for line in text.replace("\r\n", "\n").replace("\r", "\n").split("\n"):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if not os.path.isabs(line):
            out.append((os.path.join(base, line), os.path.normpath(line)))
            continue
        rel = os.path.relpath(line, base)
        name = rel if not rel.startswith(os.pardir) else os.path.splitdrive(os.path.normpath(line))[1]
        out.append((line, name.lstrip(os.sep)))
    return out


# ====================================================================== views
@dataclass(frozen=True)
class OrbitViews:
    """`count` cameras per mesh on the bounding sphere of its framed box
    (hbao_wgpu.framing.frame_bounds: the bounding box without a large flat ground;
    centre of the box, radius half its diagonal), looking at the centre.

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
        # The CLI's --views/--elevations/--distance/--fov land here: a bad value stops
        # the batch before rendering (test_bad_views_stop_before_rendering).
        object.__setattr__(self, "count", integer("orbit view count (--views)", self.count, 1))
        # Each view is at least one item: a count over the bound batch_items is refused
        # before its specs are made (--views 1000000000 built a list until memory ran
        # out: tests/cpu/test_reliability_26.py::test_orbit_view_count_is_bounded).
        if self.count > (cap := limit("batch_items")):
            raise ValueError(
                f"orbit view count (--views) {self.count:,} is more than the {cap:,} items a batch may plan "
                f"({where('batch_items')}; docs/limits.md): use fewer views, or raise the bound"
            )
        els = self.elevations if isinstance(self.elevations, Iterable) else [self.elevations]
        els = tuple(number("orbit elevation (--elevations)", e, -90.0, 90.0, "degrees") for e in els)
        if not els:
            raise ValueError("orbit elevations (--elevations) must not be empty")
        object.__setattr__(self, "elevations", els)
        object.__setattr__(self, "distance", _orbit_distance("orbit distance (--distance)", self.distance))
        object.__setattr__(self, "fov_y_deg", _fov("orbit fov_y_deg (--fov)", self.fov_y_deg))
        object.__setattr__(self, "azimuth0", number("orbit azimuth0", self.azimuth0, unit="degrees"))
        for k in range(min(len(els), self.count)):  # what else Camera checks (one view per elevation)
            validate_spec(self._spec(k), "orbit views")

    def _spec(self, k: int) -> dict:
        return {
            "kind": "orbit",
            "azimuth": self.azimuth0 + 360.0 * k / self.count,
            "elevation": self.elevations[k % len(self.elevations)],
            "distance": self.distance,
            "fov_y_deg": self.fov_y_deg,
        }

    def specs(self) -> list[dict]:
        return [self._spec(k) for k in range(self.count)]


def _orbit_distance(what: str, v) -> float:
    d = number(what, v, unit="bounding radii")
    if not d > 1.0:
        raise ValueError(f"{what} must be > 1 bounding radius (outside the bounding sphere), got {d!r}")
    return d


def _fov(what: str, v) -> float:
    f = number(what, v, unit="degrees")
    if not 0.0 < f < 180.0:
        raise ValueError(f"{what} must be in (0, 180) degrees, got {f!r}")
    return f


def check_items(n_meshes: int, n_views: int) -> None:
    """ValueError unless a batch of `n_meshes` x `n_views` items is within the bound
    batch_items; checked before the views are validated (each camera list entry makes a
    Camera: 16 MiB of small entries took minutes before the bound refused them:
    tests/cpu/test_reliability_26.py::test_camera_list_count_is_bounded_before_validation)."""
    if n_meshes * n_views > (cap := limit("batch_items")):
        raise ValueError(
            f"{n_meshes:,} meshes x {n_views:,} views = {n_meshes * n_views:,} items, more than the "
            f"{cap:,} a batch may plan ({where('batch_items')}; docs/limits.md): split the batch, or raise the bound"
        )


def load_camera_list(path, size=None, meshes: int = 1) -> list[dict]:
    """View specs from a JSON file: a list (or {"cameras": [...]}) of objects, each either

    * absolute: {"eye": [x, y, z], "target": [..], "up"?: [..], "near"?, "far"?, projection?}
    * orbit, relative to each mesh's bounding sphere:
      {"azimuth": deg, "elevation": deg, "distance"?: radii (2.5), projection?}

    projection: at most one of "fov_y_deg" (default 50), "intrinsics": {"fx", "fy",
    "cx", "cy" (pixels), "convention"?: "opencv" | "opengl"} or "ortho":
    {"half_width"?, "half_height"?} (world units; an orbit view may give {}: a half
    height of 1.1 framed bounding radii).  docs/cameras.md has the details.
    "width"/"height" may be given per camera; otherwise the batch's `size` (width,
    height) is used, which intrinsics are checked against (see `validate_spec`).
    Every entry is validated here; errors name the file and entry.  A camera list may
    come from someone else and is read as a scene file is: only a regular file (a FIFO
    or /dev/zero is refused at once) of at most the bound camera_list_bytes (16 MiB),
    UTF-8 JSON nested at most json_depth (32) deep (hbao_wgpu.bounds; docs/cameras.md),
    whose entries times `meshes` are within the bound batch_items (`check_items`).
    """
    path = os.fspath(path)
    text = read_text(path, "camera list", limit("camera_list_bytes"), where("camera_list_bytes"))
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"camera list {path}: invalid JSON at line {e.lineno} column {e.colno}: {e.msg}") from None
    except RecursionError:
        data = None  # nested too deeply for the parser: the bound below says so
    depth = limit("json_depth")
    if data is None or nesting_depth(data, depth) > depth:
        raise ValueError(
            f"camera list {path}: not a camera list: its values are nested more than {depth} deep "
            f"({where('json_depth')}); a camera list is a list of camera objects"
        )
    if isinstance(data, dict):
        data = data.get("cameras")
    if not isinstance(data, list) or not data:
        raise ValueError(f"camera list {path}: expected a non-empty JSON list of cameras (or {{'cameras': [...]}})")
    try:
        check_items(meshes, len(data))
    except ValueError as e:
        raise ValueError(f"camera list {path}: {e}") from None
    return [_spec_from(c, f"camera list {path}: entry {i}", size) for i, c in enumerate(data)]


def _spec_from(c, where: str, size=None) -> dict:
    """A view spec from a dict (kind inferred from its keys) or a Camera, validated."""
    if isinstance(c, Camera):
        spec = {"kind": "absolute", "width": c.width, "height": c.height, **projection_of(c)}
        return validate_spec({**spec, **{k: getattr(c, k) for k in POSE_KEYS}}, where)
    if not isinstance(c, dict):
        raise TypeError(f"{where} must be a Camera or an object (dict), got {type(c).__name__}")
    if "kind" not in c:
        if "eye" in c:
            c = {"kind": "absolute", **c}
        elif "azimuth" in c and "elevation" in c:
            c = {"kind": "orbit", **c}
        else:
            raise ValueError(f"{where} needs 'eye' (absolute) or 'azimuth' and 'elevation' (orbit)")
    return validate_spec(c, where, size)


def validate_spec(spec: dict, where: str = "view", size=None) -> dict:
    """The spec with numbers checked and normalised (floats, ints), defaults filled in.
    Orbit: azimuth, elevation in [-90, 90], distance > 1 radius, fov_y_deg in (0, 180);
    absolute: what Camera accepts; either: one projection at most (fov_y_deg,
    intrinsics or ortho).  width/height, if given, integers in [1, MAX_SIDE]; `size`
    (width, height): the batch's, for a spec without its own.  Intrinsics ranges depend
    on the image size: with neither, they are checked when the batch resolves the
    camera (`resolve_camera`)."""
    kind = spec.get("kind")
    if kind not in ("orbit", "absolute"):
        raise ValueError(f"{where}: kind must be 'orbit' or 'absolute', got {kind!r}")
    allowed = ORBIT_KEYS if kind == "orbit" else ABSOLUTE_KEYS
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown} for an {kind} camera; allowed: {list(allowed)}")
    one_projection({k: k in spec for k in PROJECTION_KEYS}, where)
    out = {"kind": kind}
    if kind == "orbit":
        out.update(ORBIT_DEFAULTS, **{k: v for k, v in spec.items() if k != "kind"})
        out["azimuth"] = number(f"{where} azimuth", out["azimuth"], unit="degrees")
        out["elevation"] = number(f"{where} elevation", out["elevation"], -90.0, 90.0, "degrees")
        out["distance"] = _orbit_distance(f"{where} distance", out["distance"])
        if "intrinsics" not in out and "ortho" not in out:
            out["fov_y_deg"] = _fov(f"{where} fov_y_deg", out.get("fov_y_deg", ORBIT_FOV))
    else:
        out.update({k: v for k, v in spec.items() if k != "kind"})
    if "intrinsics" in out:
        out["intrinsics"] = parse_intrinsics(out["intrinsics"], f"{where} intrinsics")
    if "ortho" in out:
        out["ortho"] = parse_ortho(out["ortho"], f"{where} ortho", allow_empty=kind == "orbit")
    for n in ("width", "height"):
        if n in out:
            out[n] = integer(f"{where} {n}", out[n], 1, MAX_SIDE)
    w, h = size or (1, 1)
    sized = size is not None or ("width" in out and "height" in out)
    probe = out if sized else {k: v for k, v in out.items() if k != "intrinsics"}
    try:
        cam = _camera(probe, [[-1.0] * 3, [1.0] * 3], w, h)  # the rest of Camera's checks
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    if kind == "absolute":  # the pose normalised as the Camera holds it
        out.update({k: v for k, v in camera_dict(cam).items() if k in out and k in (*POSE_KEYS, "fov_y_deg")})
    return out


def view_specs(views, size=None, meshes: int = 1) -> list[dict]:
    """Validated view specs from OrbitViews, an int (orbit count), a camera list file
    or a sequence of Camera / view dicts; size: the batch's (width, height), which
    intrinsics without their own width and height are checked against; meshes: how
    many meshes the views are for (their items are bounded before a camera list's
    entries are validated: `check_items`)."""
    if isinstance(views, OrbitViews):
        return views.specs()
    if isinstance(views, int) and not isinstance(views, bool):
        return OrbitViews(views).specs()
    if isinstance(views, (str, os.PathLike)):
        return load_camera_list(views, size, meshes)
    if isinstance(views, Sequence):
        out = [_spec_from(v, f"view {i}", size) for i, v in enumerate(views)]
        if not out:
            raise ValueError("no views given")
        return out
    raise TypeError(
        f"views must be OrbitViews, an int (orbit count), a camera list file or a list of cameras, got {views!r}"
    )


def camera_dict(c: Camera) -> dict:
    """Every field of a Camera, JSON-ready (the manifest's "view"): ``Camera(**d)``
    gives the camera back.  intrinsics: [fx, fy, cx, cy] in OpenCV pixels, or None;
    ortho: [half_width, half_height], or None (fov_y_deg then unused)."""
    return {
        "eye": list(c.eye),
        "target": list(c.target),
        "up": list(c.up),
        "fov_y_deg": c.fov_y_deg,
        "near": c.near,
        "far": c.far,
        "width": c.width,
        "height": c.height,
        "intrinsics": None if c.intrinsics is None else list(c.intrinsics),
        "ortho": None if c.ortho is None else list(c.ortho),
    }


def resolve_camera(spec: dict, bounds, width: int, height: int) -> Camera:
    """The Camera of a view spec for a mesh whose framed box (framing.frame_bounds) is
    `bounds` (2, 3): orbit views look at it."""
    return _camera(validate_spec(spec, size=(width, height)), bounds, width, height)


def _camera(spec: dict, bounds, width: int, height: int) -> Camera:
    w, h = spec.get("width", width), spec.get("height", height)
    proj = {k: spec[k] for k in PROJECTION_KEYS if k in spec}
    if spec["kind"] != "orbit":
        return make_camera(w, h, **{k: spec[k] for k in POSE_KEYS if k in spec}, **proj)
    orbit = Camera.around_bounds(
        bounds, spec["azimuth"], spec["elevation"], distance=spec["distance"], width=w, height=h
    )
    if "ortho" in proj:
        # Camera.around_bounds's radius: half the box diagonal, 1 for a point
        proj["ortho"] = orbit_ortho(proj["ortho"], bounding_radius(bounds) or 1.0)
    return make_camera(w, h, **{k: getattr(orbit, k) for k in POSE_KEYS}, **proj)
