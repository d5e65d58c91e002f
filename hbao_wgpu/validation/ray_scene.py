"""The ray tracer's casting (Embree, through embreex): a mesh committed to Embree
(:class:`RayScene`, its queries split across threads) and the primary rays through the
pixel centres (:func:`trace_gbuffer`).  :mod:`hbao_wgpu.validation.raytrace` traces the
AO on them and re-exports both.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..camera import Camera
from ..checks import integer

_INSTALL_HINT = (
    "ground-truth ray tracing needs the optional dependency embreex: pip install '.[reference]' in the clone "
    "(or pip install embreex)"
)

# Smallest batch worth splitting across threads.
_MIN_RAYS_PER_THREAD = 8192
# Largest batch of primary rays (each needs ~250 bytes of temporaries; they
# are few, so small batches cost nothing).
_PRIMARY_BATCH = 1 << 18


def _embreex():
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(_INSTALL_HINT) from exc
    return rtcore_scene, TriangleMesh


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------
# scene


class RayScene:
    """A triangle mesh committed to Embree, reusable across calls.

    mesh: a ``trimesh.Trimesh`` (or anything with ``vertices`` (V, 3) and
    ``faces`` (F, 3)) in world units.  Embree stores vertices as float32.
    threads: worker threads for ray queries (default: the usable CPU cores).

    Attributes: ``face_normals`` (F, 3) float64 unit geometric normals
    (right-hand rule on the face's vertex order; zero for degenerate faces),
    ``n_faces``, ``threads``.
    """

    def __init__(self, mesh, threads: int | None = None):
        rtcs, TriangleMesh = _embreex()
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"mesh vertices must be (V, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
            raise ValueError(f"mesh faces must be (F, 3) with F >= 1, got {faces.shape}")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("mesh vertices must be finite")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError("mesh faces index outside the vertex array")
        if len(vertices) >= 2**31 or len(faces) >= 2**31:
            raise ValueError("mesh too large for Embree's 32-bit indices")
        faces = faces.astype(np.int32)
        self.threads = _cpu_count() if threads is None else integer("threads", threads, lo=1)
        # Robust traversal: no rays slip through the shared edges of large,
        # coarse triangles (the ground planes of the closed-form scenes).
        self._scene = rtcs.EmbreeScene(robust=True)
        self._geometry = TriangleMesh(self._scene, vertices.astype(np.float32), faces)
        v0 = vertices[faces[:, 0]]
        normals = np.cross(vertices[faces[:, 1]] - v0, vertices[faces[:, 2]] - v0)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        np.divide(normals, length, out=normals, where=length > 0)  # degenerate: stays 0
        self.face_normals = normals
        self.n_faces = len(faces)
        # Embree builds its BVH on the first query; do it here, single-threaded,
        # so that later concurrent queries only read the scene.
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0.0, 0.0, 1.0]], np.float32), query="DISTANCE")

    # Each query takes float32 C-contiguous (M, 3) origins and directions and
    # splits the batch across threads; rays are independent, so the results do
    # not depend on the split.
    def _run(self, origins, directions, tfar, query, pool):
        m = len(origins)
        parts = 1 if pool is None else min(self.threads, max(1, m // _MIN_RAYS_PER_THREAD))
        tfar_is_array = isinstance(tfar, np.ndarray)

        def one(sl):
            d = tfar[sl] if tfar_is_array else tfar
            return self._scene.run(
                origins[sl], directions[sl], dists=d, query=query, output=1 if query == "INTERSECT" else None
            )

        if parts == 1:
            return one(slice(0, m))
        edges = np.linspace(0, m, parts + 1).astype(int)
        results = list(pool.map(one, [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=False)]))
        if query == "INTERSECT":
            return {k: np.concatenate([r[k] for r in results]) for k in ("primID", "tfar")}
        return np.concatenate(results)

    def first_hit(self, origins, directions, tfar=None, pool=None):
        """Closest hits: returns (t (M,) float32, face (M,) int32, -1 on a miss)."""
        out = self._run(origins, directions, tfar, "INTERSECT", pool)
        return out["tfar"], out["primID"]

    def distance(self, origins, directions, tfar=None, pool=None):
        """First-hit distances (M,) float32; a miss returns tfar (1e37 if None)."""
        return self._run(origins, directions, tfar, "DISTANCE", pool)

    def occluded(self, origins, directions, tfar=None, pool=None):
        """(M,) bool: something lies along the ray before tfar."""
        return self._run(origins, directions, tfar, "OCCLUDED", pool) != -1


def _as_scene(mesh) -> RayScene:
    return mesh if isinstance(mesh, RayScene) else RayScene(mesh)


# --------------------------------------------------------------------------
# primary rays


def trace_gbuffer(mesh, camera: Camera, chunk_rays: int = 2_000_000) -> dict:
    """Ray-traced G-buffer: primary hits through pixel centres.

    mesh: ``trimesh.Trimesh`` in world units (or a :class:`RayScene`).
    camera: :class:`~hbao_wgpu.camera.Camera`; hits are kept only between its
    near and far planes (view depth ``-z_view`` in [near, far]), as the
    rasterizer clips.
    chunk_rays: at most this many primary rays are traced per batch
    (bounds temporary memory; batches are also capped at 262144 rays).
    Memory: ~130 bytes a pixel for the outputs, plus the camera's float64
    pixel rays.

    Returns a dict of (H, W) images, H = camera.height, W = camera.width,
    row 0 at the top:

    ``position_view``  (H, W, 3) float32, view space (OpenGL: camera looks
                       down -z), NaN on background;
    ``normal_view``    (H, W, 3) float32 unit geometric face normal, flipped
                       to face the camera, view space; zeros on background;
    ``hit``            (H, W) bool;
    ``depth_view``     (H, W) float32 view depth ``-z_view`` (world units,
                       > 0), NaN on background;
    ``position_world`` (H, W, 3) float64, NaN on background;
    ``normal_world``   (H, W, 3) float64, zeros on background;
    ``face_index``     (H, W) int32 hit triangle, -1 on background.
    """
    scene = _as_scene(mesh)
    chunk_rays = integer("chunk_rays", chunk_rays, lo=1)
    H, W = camera.height, camera.width
    origins, dirs = camera.pixel_rays()  # the eye, or one origin a pixel (orthographic: parallel rays)
    dirs = dirs.reshape(-1, 3)
    origins = origins.reshape(-1, 3) if origins.ndim > 1 else origins
    view = camera.view_np()
    rot, trans = view[:3, :3], view[:3, 3]
    n = H * W
    face = np.full(n, -1, dtype=np.int32)
    pos_w = np.full((n, 3), np.nan)
    nrm_w = np.zeros((n, 3))
    pos_v = np.full((n, 3), np.nan, dtype=np.float32)
    nrm_v = np.zeros((n, 3), dtype=np.float32)
    step = min(chunk_rays, _PRIMARY_BATCH)
    with ThreadPoolExecutor(scene.threads) as pool:
        for a in range(0, n, step):
            org = origins[a : a + step] if origins.ndim > 1 else origins
            ok, fh, p, fn = _primary_hits(scene, camera, org, dirs[a : a + step], pool)
            rows = a + ok
            face[rows], pos_w[rows], nrm_w[rows] = fh, p, fn
            pos_v[rows] = p @ rot.T + trans
            nrm_v[rows] = fn @ rot.T
    return {
        "position_view": pos_v.reshape(H, W, 3),
        "normal_view": nrm_v.reshape(H, W, 3),
        "hit": (face >= 0).reshape(H, W),
        "depth_view": (-pos_v[:, 2]).reshape(H, W),
        "position_world": pos_w.reshape(H, W, 3),
        "normal_world": nrm_w.reshape(H, W, 3),
        "face_index": face.reshape(H, W),
    }


def _primary_hits(scene, camera, eye, d, pool):
    """Closest hits of the rays eye + t d (d: (M, 3) float64; eye (3,) or one origin per
    ray, (M, 3), on the plane through the eye) between the camera's near and far planes:
    (indices into d of the hits, their faces, world points, face normals flipped to face
    the camera)."""
    # Start each ray on the near plane and stop it at the far plane.
    cos_fwd = d @ -camera.view_np()[2, :3]  # world-space viewing direction (view -z)
    t_near = camera.near / cos_fwd
    org = np.ascontiguousarray(eye + t_near[:, None] * d, dtype=np.float32)
    seg = (camera.far / cos_fwd - t_near).astype(np.float32)
    th, fh = scene.first_hit(org, np.ascontiguousarray(d, dtype=np.float32), seg, pool)
    del org, seg
    ok = np.flatnonzero(fh >= 0)
    dh = d[ok]
    p = (eye[ok] if eye.ndim > 1 else eye) + (t_near[ok] + th[ok])[:, None] * dh
    fn = scene.face_normals[fh[ok]]
    fn[np.einsum("ij,ij->i", fn, dh) > 0.0] *= -1.0  # face the camera
    return ok, fh[ok], p, fn
