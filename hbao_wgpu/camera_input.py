"""Camera projections as people write them outside Python: a scene file's
``[[camera]]`` ``intrinsics`` / ``ortho`` tables, a batch camera list's
``"intrinsics"`` / ``"ortho"`` objects and the CLI's ``--intrinsics`` / ``--ortho``.

Each is parsed here one way and turned into a `Camera` by the library's own
constructors (`Camera.from_intrinsics`, `Camera.orthographic`), so every path renders
what the library call with the equivalent Camera renders, bit for bit
(tests/integration/test_cameras.py).  docs/cameras.md documents the forms.
"""

from __future__ import annotations

from . import checks
from .camera import CONVENTIONS, ORTHO_RANGE, Camera

INTRINSICS_KEYS = ("fx", "fy", "cx", "cy", "convention")
ORTHO_KEYS = ("half_width", "half_height")
# The half height of an orthographic orbit view given no extents, in bounding radii
# of the framed box: the whole bounding sphere fits, with a margin
# (test_cameras.py::test_orbit_ortho_defaults_to_the_bounding_sphere).
ORBIT_ORTHO_MARGIN = 1.1
# The keys that choose a projection: at most one of them (fov_y_deg: a centred perspective).
PROJECTION_KEYS = ("fov_y_deg", "intrinsics", "ortho")


def _table(table, at: str, keys) -> dict:
    if not isinstance(table, dict):
        raise TypeError(f"{at} must be a table of {', '.join(keys)}, got {table!r} ({type(table).__name__})")
    unknown = [k for k in table if k not in keys]
    if unknown:
        raise ValueError(f"{at}.{unknown[0]}: unknown key; allowed: {', '.join(keys)}")
    return table


def parse_intrinsics(table, at: str) -> dict:
    """{fx, fy, cx, cy (pixels), convention ('opencv' by default)} from a table; `at`
    names it in errors.  The ranges (which depend on the image size) are the Camera's."""
    t = _table(table, at, INTRINSICS_KEYS)
    missing = [k for k in INTRINSICS_KEYS[:4] if k not in t]
    if missing:
        raise ValueError(
            f"{at} needs {', '.join(missing)}: intrinsics are fx, fy, cx, cy in pixels "
            f"(and convention, one of {', '.join(CONVENTIONS)}; default opencv)"
        )
    out: dict = {k: checks.number(f"{at}.{k}", t[k]) for k in INTRINSICS_KEYS[:4]}
    out["convention"] = checks.choice(f"{at}.convention", t.get("convention", "opencv"), CONVENTIONS)
    return out


def parse_ortho(table, at: str, allow_empty: bool = False) -> dict:
    """{half_width?, half_height?} (world units) from a table; at least one unless
    `allow_empty` (an orbit view then frames the bounding sphere: `orbit_ortho`)."""
    t = _table(table, at, ORTHO_KEYS)
    # the range here, not only in Camera: there a bad half height shows as the half width it implies
    lo, hi = ORTHO_RANGE
    out = {k: checks.number(f"{at}.{k}", t[k], lo, hi, "world units") for k in ORTHO_KEYS if k in t}
    if not out and not allow_empty:
        raise ValueError(
            f"{at} needs half_width or half_height (world units), or both; the other follows the image's aspect"
        )
    return out


def one_projection(given: dict, at: str) -> None:
    """ValueError unless at most one of `given` (name as the user wrote it -> whether
    it was given) is given: a camera is a fov perspective, an intrinsics perspective or
    an orthographic camera."""
    names = [name for name, on in given.items() if on]
    if len(names) > 1:
        raise ValueError(
            f"{at}: {' and '.join(names)} exclude each other (give one of {', '.join(given)}: "
            "a field of view, pinhole intrinsics or an orthographic view)"
        )


def orbit_ortho(ortho: dict, radius: float) -> dict:
    """An orbit view's ortho table: as given, or, empty, a half height of
    ORBIT_ORTHO_MARGIN x the framed bounding radius."""
    return dict(ortho) if ortho else {"half_height": ORBIT_ORTHO_MARGIN * radius}


def make_camera(width: int, height: int, *, fov_y_deg=None, intrinsics=None, ortho=None, **pose) -> Camera:
    """The Camera of a pose (eye, target, up, near, far: as `Camera` takes them, its
    defaults where left out) and one projection: intrinsics (`parse_intrinsics`),
    ortho (`parse_ortho`), or fov_y_deg (None: the Camera's default)."""
    if intrinsics is not None:
        i = intrinsics
        return Camera.from_intrinsics(
            i["fx"], i["fy"], i["cx"], i["cy"], width, height, convention=i["convention"], **pose
        )
    if ortho is not None:
        hw, hh = ortho.get("half_width"), ortho.get("half_height")
        return Camera.orthographic(hw, hh, width=width, height=height, **pose)
    kw = {} if fov_y_deg is None else {"fov_y_deg": fov_y_deg}
    return Camera(width=width, height=height, **pose, **kw)


def projection_of(camera: Camera) -> dict:
    """The projection keyword of `make_camera` that gives `camera`'s own projection."""
    if camera.intrinsics is not None:
        return {"intrinsics": dict(zip(INTRINSICS_KEYS, (*camera.intrinsics, "opencv"), strict=True))}
    if camera.ortho is not None:
        return {"ortho": dict(zip(ORTHO_KEYS, camera.ortho, strict=True))}
    return {"fov_y_deg": camera.fov_y_deg}
