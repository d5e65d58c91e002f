"""Meshes in: anything trimesh loads, flattened to one world-space triangle list.

Also the built-in demo scene: objects resting on a floor in a corner of two
walls, built from trimesh primitives.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import trimesh

from .camera import Camera


@dataclass(frozen=True)
class TriangleSoup:
    """World-space geometry ready for upload.

    vertices: (N, 3) float32, finite.  faces: (M, 3) uint32 indices into vertices.
    bounds: (2, 3) float64 axis-aligned box (min, max).
    """

    vertices: np.ndarray
    faces: np.ndarray
    # Per-part face ranges of the flattened input (one part per mesh given), for
    # frustum culling: ((first_face, face_count), ...); empty = one part, everything.
    part_ranges: tuple = ()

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


def _as_trimesh(obj) -> trimesh.Trimesh:
    parts = _as_parts(obj)
    return parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)


def _as_parts(obj) -> list:
    """`obj` as a list of world-space Trimesh parts (one per mesh given), in the order
    trimesh.util.concatenate stacks their faces."""
    if isinstance(obj, TriangleSoup):
        return [trimesh.Trimesh(obj.vertices, obj.faces, process=False)]
    if isinstance(obj, (str, os.PathLike)):
        path = os.fspath(obj)
        if not os.path.exists(path):
            raise ValueError(f"mesh file not found: {path}")
        try:
            obj = trimesh.load(path, process=False)
        except Exception as e:  # trimesh raises many types for bad files
            raise ValueError(f"could not load mesh file {path}: {e}") from e
    if isinstance(obj, trimesh.Scene):
        # dump() applies every node's transform; an empty scene gives [].
        geoms = [g for g in obj.dump() if isinstance(g, trimesh.Trimesh)]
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


def to_soup(obj) -> TriangleSoup:
    """Flatten `obj` (Trimesh, Scene, path, list, TriangleSoup) to world-space triangles.

    Raises ValueError for empty geometry, non-finite vertices or bad indices.
    """
    if isinstance(obj, TriangleSoup):
        return obj
    parts = _as_parts(obj)
    m = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
    counts = np.array([len(p.faces) for p in parts])
    ranges = tuple((int(a), int(n)) for a, n in zip(np.cumsum(counts) - counts, counts, strict=False) if n > 0)
    v = np.asarray(m.vertices, dtype=np.float64)
    f = np.asarray(m.faces)
    if len(f) == 0 or len(v) == 0:
        raise ValueError("the mesh is empty (no faces); give at least one triangle")
    if not np.all(np.isfinite(v)):
        bad = int((~np.isfinite(v)).any(axis=1).sum())
        raise ValueError(f"the mesh has {bad} vertices with NaN or Inf coordinates; all must be finite")
    if np.abs(v).max() > 3e38:
        raise ValueError("the mesh has vertex coordinates beyond float32 range (|x| > 3e38)")
    if f.ndim != 2 or f.shape[1] != 3 or f.min() < 0 or f.max() >= len(v):
        raise ValueError("the mesh faces must be (M, 3) indices into its vertices")
    if counts.sum() != len(f):  # concatenate dropped or merged something: one part
        ranges = ()
    return TriangleSoup(v.astype(np.float32), f.astype(np.uint32), ranges)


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
    return trimesh.util.concatenate(parts)


def demo_camera(width: int = 512, height: int = 512) -> Camera:
    """The camera the demo scene is shown with."""
    return Camera(
        eye=(2.6, 2.2, 3.0), target=(-0.3, 0.4, -0.6), fov_y_deg=50.0, near=0.1, far=20.0, width=width, height=height
    )
