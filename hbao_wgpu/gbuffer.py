"""A G-buffer from elsewhere (another renderer), checked and brought to the layout
the passes read: (H, W, 4) float32, view-space unit normal xyz facing the camera
and encoded depth.

The rules (tests/gpu/test_gbuffer_input.py guards each):
* normals (H, W, 3) and depth (H, W), finite real numbers;
* a normal of length 0 marks background (its depth is ignored); every other normal,
  of 1e-200 or 1e200 too (normalised from its largest component, so its square
  neither underflows to background nor overflows),
  is normalised (one already of unit length to 1e-6 is used as given, so this
  library's own G-buffer goes through bit for bit), and one pointing away from the
  camera (dot with the pixel's view ray > 1e-6) is flipped, as the G-buffer pass
  does for meshes whatever their winding;
* normals None (depth alone): background is where the depth is not finite (NaN,
  inf) or is the encoding's clear value ('ogl' 1.0, the far plane; 'linear' 0.0);
  the normals pass (wgsl/normals.wgsl) derives every other pixel's normal from the
  view positions of its neighbours (on each axis the one nearer in depth);
* the depth of a surface pixel must lie in the encoding's range: 'ogl' (the HBAO
  report's NDC depth) in [0, 1], i.e. between near and far; 'linear' (view distance
  -z) > 0 and at most the float32 maximum (3.4028e38; a larger one, 1e300 say, would
  become inf on the GPU, where the bilateral blur spread it as NaN).  Anything else is
  a ValueError naming how many pixels and the first one: such a depth puts the surface
  behind the camera or beyond float32
  (tests/cpu/test_reliability_26.py::test_linear_depth_beyond_float32_is_refused).

A second layer (Settings.layers = 2, `depth2`; tests/gpu/test_layers.py
test_given_second_layer_*): the depth of the nearest surface behind the visible one per
pixel, as Renderer.render's depth peel makes it.  The march reads its view z only (the
occluder candidate under a sample texel), so no layer-2 normals are taken.
* depth2 (H, W), the shape of depth, in the same encoding; background (nothing
  behind) where it is not finite or is the encoding's clear value, as for depth alone;
* a surface pixel of layer 2 must lie in the encoding's range, where layer 1 has a
  surface, and at least layer_separation x R behind layer 1 (view z2 <= z1 - that,
  to LAYER_TOL relative): layer 2 in front of layer 1, closer than the separation or
  under layer-1 background is a ValueError naming how many pixels and the first one.
"""

from __future__ import annotations

import numpy as np

from .camera import MAX_SIDE, Camera, Projection
from .settings import Settings

FLOAT32_MAX = float(np.finfo(np.float32).max)

UNIT_TOL = 1e-6  # |n|^2 within this of 1: already unit (float32 normalisation is exact to ~1e-7)
FLIP_TOL = 1e-6  # cos of the angle past 90 degrees at which a normal counts as facing away
# relative slack of the layer-2 separation rule: the depths arrive as float32 (relative
# rounding 6e-8, 'ogl' decodes amplify it by about far / near); 1e-5 |z1| lets a layer
# placed exactly at the separation pass and is far below any separation one would set
LAYER_TOL = 1e-5


def as_projection(projection) -> Projection:
    """A `Projection` from a Projection, a Camera or a (4, 4) OpenGL matrix (perspective,
    centred or off-centre, or orthographic: `Projection.from_matrix`)."""
    if isinstance(projection, Projection):
        return projection
    if isinstance(projection, Camera):
        return Projection.from_camera(projection)
    return Projection.from_matrix(projection)


def _real(what: str, a, shape_doc: str) -> np.ndarray:
    try:
        arr = np.asarray(a)
    except ValueError as e:
        raise ValueError(f"{what} must be a rectangular array {shape_doc}: {e}") from None
    if arr.dtype == np.bool_ or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(f"{what} must be an array of real numbers {shape_doc}, got dtype {arr.dtype}")
    # The image size is checked before the float64 copy: a (100000, 100000) view of one
    # value was a 74.5 GiB MemoryError, not an error about its size
    # (tests/cpu/test_reliability_26.py::test_gbuffer_larger_than_the_largest_image_is_refused).
    if arr.ndim >= 2 and max(arr.shape[:2]) > MAX_SIDE:
        raise ValueError(f"{what} {shape_doc} must be at most {MAX_SIDE} pixels a side, got shape {arr.shape}")
    return arr.astype(np.float64)


def _first(mask: np.ndarray) -> str:
    i, j = np.argwhere(mask)[0]
    return f"{int(mask.sum())} pixels (first: row {i}, column {j})"


def _check_depth(depth: np.ndarray, fg: np.ndarray, encoding: str) -> None:
    if encoding == "ogl":
        bad = fg & ~((depth >= 0.0) & (depth <= 1.0))
        rule = "'ogl' depth must be in [0, 1] (near to far) on surface pixels"
    else:
        bad = fg & ~((depth > 0.0) & (depth <= FLOAT32_MAX))
        rule = f"'linear' depth (view distance -z) must be > 0 and at most {FLOAT32_MAX:.8g} (float32) on surfaces"
    if bad.any():
        raise ValueError(f"{rule}; {_first(bad)} are outside, e.g. {depth[bad][0]!r}")


def _facing_camera(n: np.ndarray, proj: Projection) -> np.ndarray:
    """Normals flipped where they point away from the camera along the pixel's view ray
    (-z everywhere in an orthographic view; gbuffer.wgsl's view_ray is the same rule)."""
    ray = proj.pixel_rays(*n.shape[:2])[1]
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    away = np.sum(n * ray, axis=-1) > FLIP_TOL
    return np.where(away[..., None], -n, n)


def _depth_only(depth, proj: Projection, depth_encoding: str, what: str = "depth") -> np.ndarray:
    """The G-buffer of a depth-only input: a placeholder unit normal (0, 0, 1) on surface
    pixels, which the normals pass replaces; background (0, 0, 0, 1)."""
    d = _real(what, depth, "(H, W)")
    if d.ndim != 2:
        raise ValueError(f"{what} must be (H, W), got shape {d.shape}")
    clear = 1.0 if depth_encoding == "ogl" else 0.0
    with np.errstate(invalid="ignore"):
        fg = np.isfinite(d) & (d != clear)
    _check_depth(d, fg, depth_encoding)
    out = np.zeros(d.shape + (4,), np.float32)
    out[..., 3] = 1.0
    out[fg, 2] = 1.0
    out[fg, 3] = d[fg].astype(np.float32)
    return out


def prepare_layer2(depth2, g: np.ndarray, proj: Projection, depth_encoding: str, separation: float) -> np.ndarray:
    """The layer-2 G-buffer (H, W, 4) float32 of `depth2` behind the prepared layer-1
    G-buffer `g` (the module docstring's rules; placeholder normals (0, 0, 1), which no
    pass reads), checked against layer 1 with the minimum `separation` in view units."""
    d2 = np.asarray(depth2) if depth2 is not None else None
    if d2 is not None and d2.ndim == 2 and d2.shape != g.shape[:2]:
        raise ValueError(f"depth2 must have the shape of depth {g.shape[:2]}, got {d2.shape}")
    g2 = _depth_only(depth2, proj, depth_encoding, "depth2")
    has1, has2 = np.sum(g[..., :3] ** 2, -1) > 0.0, g2[..., 2] > 0.0
    if (bad := has2 & ~has1).any():
        raise ValueError(f"depth2 has a surface where layer 1 is background; {_first(bad)}")
    z1 = view_z(g[..., 3].astype(np.float64), proj, depth_encoding)
    z2 = view_z(g2[..., 3].astype(np.float64), proj, depth_encoding)
    with np.errstate(invalid="ignore"):
        bad = has2 & ~(z2 <= z1 - separation + LAYER_TOL * np.abs(z1))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(
            f"depth2 must lie at least layer_separation x R = {separation:g} view units behind layer 1 (or be "
            f"background); {_first(bad)} are in front or closer, e.g. {z1[i, j] - z2[i, j]:g} behind"
        )
    return g2


def prepare_gbuffer(normals, depth, projection, depth_encoding: str) -> tuple[np.ndarray, Projection]:
    """The (H, W, 4) float32 G-buffer and the Projection for `render_gbuffer_input`;
    normals None: depth alone (`_depth_only`)."""
    if depth is None or projection is None:
        raise TypeError("ao_from_gbuffer needs depth and projection (normals may be None: derived from depth)")
    if normals is None:
        proj = as_projection(projection)
        return _depth_only(depth, proj, depth_encoding), proj
    n = _real("normals", normals, "(H, W, 3)")
    d = _real("depth", depth, "(H, W)")
    if n.ndim != 3 or n.shape[2] != 3:
        raise ValueError(f"normals must be (H, W, 3), got shape {n.shape}")
    if d.shape != n.shape[:2]:
        raise ValueError(f"depth must be (H, W) = {n.shape[:2]}, got shape {d.shape}")
    for what, bad in (("normals", ~np.isfinite(n).all(-1)), ("depth", ~np.isfinite(d))):
        if bad.any():
            raise ValueError(f"{what} must be finite (mark background with a zero normal); {_first(bad)} are not")
    proj = as_projection(projection)
    # Background is a normal of length 0 exactly: one of 1e-200 or 1e200 is a direction too
    # (its square underflows or overflows, so it is normalised from its largest component).
    big = np.max(np.abs(n), axis=-1)
    fg = big > 0.0
    _check_depth(d, fg, depth_encoding)
    with np.errstate(over="ignore", under="ignore"):
        unit = np.abs(np.sum(n * n, axis=-1) - 1.0) <= UNIT_TOL
    with np.errstate(invalid="ignore", divide="ignore", under="ignore"):
        m = n / big[..., None]  # components in [-1, 1]
        scaled = m / np.sqrt(np.sum(m * m, axis=-1))[..., None]
    out = np.zeros(n.shape[:2] + (4,), np.float32)
    out[..., 3] = 1.0  # background: the clear value (0, 0, 0, 1)
    nn = np.zeros(n.shape, np.float32)
    nn[fg] = np.where(unit[fg][..., None], n[fg], scaled[fg]).astype(np.float32)  # a unit normal as given
    nn = _facing_camera(nn.astype(np.float64), proj).astype(np.float32)  # negation: exact
    out[fg, :3] = nn[fg]
    out[fg, 3] = d[fg].astype(np.float32)  # background depths (any finite value) are not cast
    return out, proj


def view_z(d: np.ndarray, proj: Projection, depth_encoding: str) -> np.ndarray:
    """View z (float64) of stored depths d (depth.wgsl decode_view_z, in float64)."""
    if depth_encoding == "linear":
        return -d
    if proj.ortho:
        return ((2.0 * d - 1.0) - proj.p23) / proj.p22
    return -proj.p23 / ((2.0 * d - 1.0) + proj.p22)


def visible_radius(g: np.ndarray, proj: Projection, depth_encoding: str) -> float:
    """The bounding radius (half the bounding-box diagonal, view space) of the surface
    points of a prepared G-buffer: the scene size a 'scene' radius refers to."""
    fg = np.sum(g[..., :3].astype(np.float64) ** 2, -1) > 0.0
    if not fg.any():
        return 1.0  # all background: the radius is never used
    z = view_z(g[..., 3].astype(np.float64)[fg], proj, depth_encoding)
    origin, direction = (a[fg] for a in proj.pixel_rays(*fg.shape))
    p = origin + direction * -z[:, None]
    return float(np.linalg.norm(p.max(0) - p.min(0)) / 2) or float(np.abs(z).max())


def check_layers(settings: Settings, has_mesh: bool, has_layer2: bool = False) -> None:
    """Settings.layers = 2 peels the mesh again (at the AO resolution, at the pixels
    layer 1's AO texels are taken from), or takes the second layer given with a G-buffer
    or depth from elsewhere (`has_layer2`; below full resolution the downsample pass takes
    it through the same texel as layer 1); 'auto' probes either, and with neither marches
    one layer."""
    if settings.layers == 1:
        if has_layer2:
            raise ValueError(
                "a second depth layer (depth2) was given but settings.layers=1: set layers=2 or 'auto' to use it"
            )
        return
    if has_mesh and has_layer2:
        raise ValueError("depth2 is for a G-buffer or depth from elsewhere: with a mesh layer 2 is peeled from it")
    if settings.layers == 2 and not has_mesh and not has_layer2:
        raise ValueError(
            "settings.layers=2 needs a second depth layer: pass depth2=... (the depth of the nearest surface at "
            "least layer_separation x R behind the visible one; hbao_wgpu/gbuffer.py has the rules), render the "
            "mesh (Renderer.render / submit), or use layers=1"
        )
