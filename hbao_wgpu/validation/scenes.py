"""Scenes the package ships for its tests and benchmarks (made on the fly, nothing stored):
random primitives written as mesh files (:func:`generate_meshes`), a generated city of
boxes (:func:`city`) and the accuracy benchmark's scene set (:func:`accuracy_scenes`).
The closed-form scenes live with their formulas in :mod:`hbao_wgpu.validation.closed_form`."""

from __future__ import annotations

import os
from typing import cast

import numpy as np
import trimesh

from ..camera import Camera
from ..scene import demo_camera, demo_scene
from . import closed_form as cf


def generate_meshes(folder, n: int, seed: int = 0, fmt: str = "ply") -> list[str]:
    """Write `n` small test scenes (random primitives on a floor) as mesh files; returns the paths."""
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


def city(n: int = 12, seed: int = 1) -> trimesh.Trimesh:
    """A generated city: an n x n grid of 1 to 3 boxes of random footprint and height
    (up to ~4 units) on a floor, one unit per cell, centred on the origin."""
    rng = np.random.default_rng(seed)
    floor = trimesh.creation.box((n + 2.0, 0.05, n + 2.0), trimesh.transformations.translation_matrix((0, -0.025, 0)))
    parts = [floor]
    for i in range(n):
        for j in range(n):
            for _ in range(rng.integers(1, 4)):
                w, d, h = rng.uniform(0.2, 0.7), rng.uniform(0.2, 0.7), rng.uniform(0.2, 2.5) ** 1.5
                x = i - n / 2 + 0.5 + rng.uniform(-0.3, 0.3)
                z = j - n / 2 + 0.5 + rng.uniform(-0.3, 0.3)
                parts.append(trimesh.creation.box((w, h, d), trimesh.transformations.translation_matrix((x, h / 2, z))))
    return cast(trimesh.Trimesh, trimesh.util.concatenate(parts))  # Trimesh parts give a Trimesh


def city_camera(size: int) -> Camera:
    """The view of :func:`city` the accuracy benchmark scores: size x size pixels, 40 degrees down."""
    return Camera.orbit((0.0, 0.5, 0.0), 11.0, 35.0, 40.0, fov_y_deg=50.0, near=0.1, far=60.0, width=size, height=size)


def accuracy_scenes(size: int) -> dict[str, tuple[trimesh.Trimesh, Camera, float]]:
    """name -> (mesh, camera, AO radius) of the accuracy benchmark: the demo scene, the
    sphere-on-floor and corner closed-form scenes and the city, each size x size pixels."""
    out = {"demo": (demo_scene(), demo_camera(size, size), 0.5)}
    for name in ("sphere_on_floor", "corner"):
        sc = cf.ALL_SCENES[name](size=size)
        out[name] = (sc.mesh, sc.camera, 1.0)
    out["city"] = (city(), city_camera(size), 0.8)
    return out
