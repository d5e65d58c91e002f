"""Scenes the package ships for its tests and benchmarks (made on the fly, nothing stored)."""

from __future__ import annotations

import os

import numpy as np


def generate_meshes(folder, n: int, seed: int = 0, fmt: str = "ply") -> list[str]:
    """Write `n` small test scenes (random primitives on a floor) as mesh files; returns the paths."""
    import trimesh

    os.makedirs(folder, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        parts = []
        floor = trimesh.creation.box(extents=(3.0, 0.1, 3.0))
        floor.apply_translation((0, -0.05, 0))
        parts.append(floor)
        for _ in range(int(rng.integers(2, 5))):
            kind = rng.integers(0, 3)
            if kind == 0:
                m = trimesh.creation.icosphere(subdivisions=2, radius=float(rng.uniform(0.2, 0.5)))
            elif kind == 1:
                m = trimesh.creation.box(extents=rng.uniform(0.2, 0.8, 3))
            else:
                m = trimesh.creation.cylinder(
                    radius=float(rng.uniform(0.1, 0.3)), height=float(rng.uniform(0.4, 1.2)), sections=16
                )
            m.apply_transform(trimesh.transformations.rotation_matrix(float(rng.uniform(0, np.pi)), (0, 1, 0)))
            lo = m.bounds[0]
            m.apply_translation((float(rng.uniform(-1, 1)), -lo[1], float(rng.uniform(-1, 1))))
            parts.append(m)
        p = os.path.join(os.fspath(folder), f"scene{i:03d}.{fmt}")
        trimesh.util.concatenate(parts).export(p)
        paths.append(p)
    return paths
