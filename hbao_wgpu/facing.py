"""Where the second depth layer may trust a fragment's facing (Settings.layers = 2).

The peel pass (wgsl/gbuffer_peel.wgsl) marks a layer-2 fragment as the back face of
a closed object from the rasteriser's front_facing.  That means something only on a
closed surface whose triangles are wound consistently: there the outward side is
known, and a fragment seen from inside is the far side of the object's volume.  On
an open surface (a plane, a panel) or one with inconsistent winding it means
nothing, and the peel treats every fragment as a front face.

`vertex_orientation` gives each vertex +1 (a closed, consistently wound component
wound outward: counter-clockwise seen from outside, the rasteriser's front face),
-1 (the same, wound inward: front_facing is reversed there) or 0 (unknown).  The
peel reads the flag flat (`@interpolate(flat, either)`: any one of a triangle's
vertices, as the backend's provoking vertex falls), so a triangle's three vertices
hold one flag: faces joined through shared vertex indices whose flags differ all get 0.
A closed component that holds another component whole (a room around what stands in
it) is a shell around a hollow, not a solid, and gets 0 too: otherwise the walls seen
from inside behind an object count as the far side of that object's volume.
Guarded by tests/gpu/test_layers.py (the closed box, the two planes and the box with
one flipped triangle) and tests/cpu/test_facing.py.

Why not trimesh (merge_vertices, graph.connected_components over face_adjacency, then
is_watertight, is_winding_consistent and the volume's sign per component, which gives
the same answers on tests/cpu/test_facing.py): its components need scipy or networkx,
neither a run-time dependency, and the per-component checks build one submesh each, so
the cost grows with the number of components: 1e6 triangles as 49 spheres take 2.75 s
against 2.57 s here, 96 000 triangles as 8 000 closed boxes 7.8 s against about 0.25 s
(process CPU time, load 4-6).
"""

from __future__ import annotations

import numpy as np

from .framing import _components


def _edges(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ok, pairs): ok (M,) is True where each of the face's three directed edges
    occurs once and its reverse occurs once (a watertight, consistently wound
    neighbourhood: trimesh's is_watertight and is_winding_consistent, per face);
    pairs (K, 2) are the faces joined by such an edge and its reverse."""
    n = int(f.max()) + 1
    a, b = f.reshape(-1), f[:, [1, 2, 0]].reshape(-1)
    key = a * n + b
    order = np.argsort(key, kind="stable")
    sk = key[order]
    once = np.ones(len(sk), bool)
    same = sk[1:] == sk[:-1]
    once[1:] &= ~same
    once[:-1] &= ~same
    i = np.clip(np.searchsorted(sk, b * n + a), 0, len(sk) - 1)
    match = (sk[i] == b * n + a) & once[i] & (a != b)
    ok = np.zeros(len(key), bool)
    ok[order] = once
    ok &= match
    face = np.arange(len(key)) // 3
    pairs = np.stack([face[ok], face[order[i[ok]]]], axis=1)
    return np.asarray(ok.reshape(-1, 3).all(axis=1)), pairs


def _winding(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(P,) generalised winding numbers of the points p (P, 3) about the triangles tri
    (T, 3, 3): the triangles' signed solid angles seen from each point over 4 pi (van
    Oosterom and Strackee 1983), +-1 inside a closed surface, 0 outside."""
    total = np.zeros(len(p))
    step = max(1, 250_000 // max(len(p), 1))  # bounds the (points x triangles) temporaries
    for t in range(0, len(tri), step):
        a, b, c = (tri[None, t : t + step, k] - p[:, None] for k in range(3))
        la, lb, lc = (np.sqrt(np.einsum("ptk,ptk->pt", x, x)) for x in (a, b, c))
        num = np.einsum("ptk,ptk->pt", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ptk,ptk->pt", a, b) * lc
            + np.einsum("ptk,ptk->pt", a, c) * lb
            + np.einsum("ptk,ptk->pt", b, c) * la
        )
        total += np.arctan2(num, den).sum(axis=1)
    return total / (2.0 * np.pi)


def _holds_another(v: np.ndarray, faces: np.ndarray, label: np.ndarray, closed: np.ndarray) -> np.ndarray:
    """(M,) bool per component label: True for a closed component (`closed` at its
    label) whose volume holds another component whole (that one's bounding box inside
    its own, and one of that one's vertices inside it by the winding number).  Such a
    component is a shell around a hollow (a room around its contents, a case), not a
    solid: seen from within, its inside is not the far side of a volume."""
    out = np.zeros(len(faces), bool)
    order = np.argsort(label, kind="stable")
    roots, start = np.unique(label[order], return_index=True)
    if len(roots) < 2 or not closed[roots].any():
        return out
    tri = v[faces[order]]
    lo = np.minimum.reduceat(tri.min(axis=1), start)
    hi = np.maximum.reduceat(tri.max(axis=1), start)
    rep = tri[start, 0]  # one vertex of each component
    end = np.append(start[1:], len(order))
    # (shell, candidate) pairs: the components whose box starts within a closed one's
    # along the axis where fewest do, then those whose box lies inside the closed one's;
    # in batches of shells, which bounds the pairs held at once
    shell = np.flatnonzero(closed[roots])
    by = np.argsort(lo, axis=0, kind="stable")
    lo_s = np.take_along_axis(lo, by, axis=0)
    first = np.stack([np.searchsorted(lo_s[:, a], lo[shell, a], "left") for a in range(3)], axis=1)
    count = np.stack([np.searchsorted(lo_s[:, a], hi[shell, a], "right") for a in range(3)], axis=1) - first
    axis = np.argmin(count, axis=1)
    first, count = first[np.arange(len(shell)), axis], count[np.arange(len(shell)), axis]
    batches = np.searchsorted(np.cumsum(count), np.arange(0, count.sum(), 2_000_000), "right")
    found = []
    for b0, b1 in zip(batches, np.append(batches[1:], len(shell)), strict=True):
        b1 = max(b1, b0 + 1)
        c = count[b0:b1]
        at = np.repeat(first[b0:b1] - np.cumsum(c) + c, c) + np.arange(c.sum())
        pi = np.repeat(shell[b0:b1], c)
        pk = by[at, np.repeat(axis[b0:b1], c)]
        keep = pk != pi
        for a in range(3):
            pi, pk = pi[keep], pk[keep]
            keep = (lo[pk, a] >= lo[pi, a]) & (hi[pk, a] <= hi[pi, a])
        found.append((pi[keep], pk[keep]))
    pi = np.concatenate([f[0] for f in found]) if found else np.zeros(0, np.int64)
    pk = np.concatenate([f[1] for f in found]) if found else np.zeros(0, np.int64)
    for i in np.unique(pi):
        k = pk[pi == i]
        chunk = max(1, 250_000 // (end[i] - start[i]))  # points per winding call: some break early
        for j in range(0, len(k), chunk):
            if (np.abs(_winding(rep[k[j : j + chunk]], tri[start[i] : end[i]])) > 0.5).any():
                out[roots[i]] = True
                break
    return out


def vertex_orientation(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(N,) float32 per vertex: +1 / -1 on closed, consistently wound components
    wound outward / inward, 0 elsewhere (module docstring).  Vertices at equal
    positions count as one, so a mesh whose corners are not shared still closes."""
    v = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    rows = np.ascontiguousarray(v).view(np.dtype((np.void, 24))).reshape(-1)  # one sortable key per position
    _, merged = np.unique(rows, return_inverse=True)
    f = merged.reshape(-1)[faces]
    ok, pairs = _edges(f)
    label = _components(pairs[:, 0], pairs[:, 1], len(f)) if len(pairs) else np.arange(len(f))
    bad = np.bincount(label, weights=~ok, minlength=len(f)) > 0
    c = v[faces] - v.mean(axis=0)
    vol = np.bincount(label, weights=np.einsum("ij,ij->i", c[:, 0], np.cross(c[:, 1], c[:, 2])), minlength=len(f))
    face_flag = np.where(bad[label], 0.0, np.sign(vol[label]))
    face_flag[_holds_another(v, faces, label, ~bad & (vol != 0))[label]] = 0.0
    # The peel reads the flag flat from any one vertex of a triangle, so all faces joined
    # through shared vertex indices get one flag: theirs where they all agree, else 0.
    corner_face = np.repeat(np.arange(len(faces)), 3)
    first_face = np.full(len(v), len(faces))
    np.minimum.at(first_face, faces.reshape(-1), corner_face)
    group = _components(corner_face, first_face[faces.reshape(-1)], len(faces))
    lo = np.full(len(faces), np.inf)
    hi = np.full(len(faces), -np.inf)
    np.minimum.at(lo, group, face_flag)
    np.maximum.at(hi, group, face_flag)
    out = np.zeros(len(v), np.float32)
    out[faces.reshape(-1)] = np.where(lo == hi, lo, 0.0)[group][corner_face]
    return out
