"""What the tools frame, and the AO radius they use when the user names none.

`frame_bounds(scene)` is the box the CLI's and the batch's automatic cameras look at,
and the box a 'scene' radius is a fraction of in the CLI, scene files and the batch
(docs/scenefile.md, "Radius").  The rule:

    Split the mesh into connected pieces (triangles sharing a vertex position).  The
    largest piece (by box diagonal) is a *ground* when it is flat (its thinnest
    principal extent under FLAT_RATIO of its widest) and its box diagonal is more
    than GROUND_RATIO times that of the box of all other pieces.  The framed box is
    the box of everything but the ground; the whole box when there is no ground.

So a 0.15-unit bunny on a 20 x 20 plate is framed as the bunny (whether the plate is
two triangles or a finely tessellated grid: the rule counts pieces, not vertices or
area), and the plate is still drawn around it.  A scene whose floor is about as large
as what stands on it (the demo's 4 x 4 floor and walls) is framed whole.
tests/integration/test_framing.py measures both cases through the CLI.
"""

from __future__ import annotations

import numpy as np
import trimesh

from .settings import Settings

#: The default 'scene' radius of the CLI, scene files and batch: a fraction of the
#: framed box's bounding radius.  Chosen by measurement (docs/scenefile.md, "Radius",
#: has the table and the command; tests/integration/test_framing.py guards the band):
#: orbit camera (azimuth 35, elevation 25, 2.5 radii), 128 x 128, default settings,
#: mean AO / 10th percentile on the object's pixels at fractions 0.15, 0.25, 0.5, 1.0:
#:   demo scene         0.97/0.87  0.94/0.78  0.87/0.61  0.77/0.45
#:   snowman on plate   0.98/0.93  0.96/0.83  0.93/0.72  0.90/0.66
#:   ring               1.00/1.00  1.00/1.00  0.99/0.95  0.94/0.69
#: At 0.5 the demo's mean is inside [0.6, 0.9] (0.87; 0.90 at 0.4) and every concave
#: scene shows its creases (10th percentile at most 0.95); at 1.0 the
#: demo's walls darken broadly (63% of its pixels below 0.9, against 42% at 0.5).
SCENE_RADIUS_FRACTION = 0.5

FLAT_RATIO = 0.05  # a slab thinner than 5% of its width is flat (the demo floor: 0.025)
GROUND_RATIO = 3.0  # a ground much larger than the rest: more than 3x its box diagonal
_QUANT = (1 << 21) - 1  # vertex positions merged on a 2^21 grid per axis (one int64 key)


def radius_defaults(kw: dict) -> dict:
    """The tools' radius rule on a dict of settings the user gave: no radius means a
    'scene' radius of SCENE_RADIUS_FRACTION (with radius_unit 'scene', or no unit);
    a radius alone stays in view units (Settings' default unit), as it always was;
    radius_unit 'scene' makes a given radius a fraction.  radius_unit 'view' without a
    radius keeps Settings' default radius (0.5 view units)."""
    if "radius" in kw or kw.get("radius_unit", "scene") != "scene":
        return dict(kw)
    return {**kw, "radius": SCENE_RADIUS_FRACTION, "radius_unit": "scene"}


def bounding_radius(box) -> float:
    """Half the diagonal of a (2, 3) box."""
    lo, hi = np.asarray(box, np.float64)
    return float(np.linalg.norm(hi - lo) / 2)


def resolve_radius(settings: Settings, box) -> Settings:
    """`settings` with a 'scene' radius made absolute (view units) against the framed
    `box`, so the renderer does not take it against the whole mesh's box (a 20 x 20
    plate would make the bunny's radius 100 times too large).  ValueError when the
    product is outside the radius range (Settings.for_scene)."""
    return settings.for_scene(bounding_radius(box) or 1.0)


def frame_bounds(scene) -> np.ndarray:
    """The (2, 3) float64 box to frame (module docstring: the rule).  `scene`: anything
    `to_soup` accepts (a TriangleSoup, Trimesh, Scene, path or a list of these)."""
    from .scene import to_soup

    soup = to_soup(scene)
    corners, labels = _pieces(soup.vertices, soup.faces)
    _, piece = np.unique(labels, return_inverse=True)
    n = int(piece.max()) + 1
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    np.minimum.at(lo, piece, corners.min(1))
    np.maximum.at(hi, piece, corners.max(1))
    whole = np.stack([lo.min(0), hi.max(0)])
    if n == 1:
        return whole
    g = int(np.argmax(np.linalg.norm(hi - lo, axis=1)))
    others = np.arange(n) != g
    rest = np.stack([lo[others].min(0), hi[others].max(0)])
    rest_size = float(np.linalg.norm(rest[1] - rest[0]))
    ground_size = float(np.linalg.norm(hi[g] - lo[g]))
    if not (0.0 < rest_size * GROUND_RATIO < ground_size and _flat(corners[piece == g].reshape(-1, 3))):
        return whole
    return rest


def _flat(points: np.ndarray) -> bool:
    """The thinnest principal extent (standard deviation) under FLAT_RATIO of the widest."""
    c = points - points.mean(0)
    c /= max(float(np.abs(c).max()), 1e-300)  # scale-free: no overflow at 1e37, no underflow at 1e-30
    ev = np.linalg.eigvalsh(c.T @ c)
    return bool(ev[0] <= (FLAT_RATIO**2) * ev[2])


def _pieces(vertices: np.ndarray, faces: np.ndarray):
    """(corner positions (M, 3, 3), piece label of each face): faces are joined when
    they share an edge, after equal vertex positions (on a 2^21 grid over the box) are
    merged, so an STL's unshared corners join but an object touching the ground at a
    single vertex stays apart (test_object_touching_the_plate_at_a_vertex_is_framed)."""
    corners = vertices[faces]
    v = corners.reshape(-1, 3)
    lo, span = v.min(0), np.ptp(v, axis=0)
    q = np.round((v - lo) / np.where(span > 0, span, 1.0) * _QUANT).astype(np.int64)
    _, merged = np.unique((q[:, 0] << 42) | (q[:, 1] << 21) | q[:, 2], return_inverse=True)
    pairs = trimesh.graph.face_adjacency(faces=merged.reshape(-1, 3))
    return corners, _components(pairs[:, 0], pairs[:, 1], len(faces))


def _components(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Connected-component label (its smallest member) of each of n nodes joined by
    the edges (a[k], b[k]): hook each edge's roots to the smaller, then jump pointers
    until every node points at its root; repeat until no edge joins two roots (NumPy
    only: trimesh's own needs scipy or networkx, neither a run-time dependency)."""
    parent = np.arange(n)
    while True:
        ra, rb = parent[a], parent[b]
        if np.array_equal(ra, rb):
            return parent
        m = np.minimum(ra, rb)
        np.minimum.at(parent, ra, m)
        np.minimum.at(parent, rb, m)
        while True:
            nxt = parent[parent]
            if np.array_equal(nxt, parent):
                break
            parent = nxt
