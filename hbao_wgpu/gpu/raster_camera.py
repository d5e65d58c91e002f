"""The camera as the rasteriser gets it: its reversed-Z projection (`proj_reversed_z`),
the clip-space map to the AO resolution (`ao_resolution_clip`), the `Camera` uniform
of wgsl/gbuffer.wgsl (`camera_block`, packed by `mat4_bytes`) and the culling test
that agrees with what that projection draws (`aabb_in_frustum`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from pyglm import glm

from ..camera import Camera, glm_mat4


def mat4_bytes(m) -> bytes:
    """A PyGLM matrix (float or double) as WGSL mat4x4<f32> bytes (column-major)."""
    with np.errstate(under="ignore"):  # entries like 1e-88 (rounding in lookAt) become 0 in float32
        return np.ascontiguousarray(np.array(m, dtype=np.float64).T, dtype=np.float32).tobytes()


def proj_reversed_z(camera: Camera):
    """The rasterizer's projection: reversed Z (near -> depth 1, far -> 0, clip z in
    [0, w]), i.e. glm.perspectiveZO (glm.orthoZO) with near and far swapped; x, y and
    w rows as in `Camera.proj_gl`.  float32 depth then keeps its relative precision
    all the way to far, so a surface just inside far is drawn
    (tests/gpu/test_gbuffer.py::test_whole_frustum_is_drawn)."""
    n, f = camera.near, camera.far
    if camera.ortho is not None:
        hw, hh = camera.ortho
        return glm.orthoZO(-hw, hw, -hh, hh, f, n)
    if camera.intrinsics is not None:
        m = camera.exact_projection().matrix()
        m[2, 2:] = (n / (f - n), n * f / (f - n))  # perspectiveZO(.., f, n)'s z row: z = -n -> 1, -f -> 0
        return glm_mat4(m)
    return glm.perspectiveZO(camera.fov_y, camera.aspect, camera.far, camera.near)


def ao_resolution_clip(width: int, height: int, factor: int) -> tuple[float, float, float, float]:
    """(sx, sy, ox, oy): the clip-space map x' = sx x + ox w, y' = sy y + oy w that takes
    the rasteriser from a width x height image to its AO resolution ceil(size / factor)
    so that AO texel i's centre (i + 1/2) sees the ray of full-resolution texel factor i's
    centre (factor i + 1/2), the texel downsample.wgsl takes: x_ao = (x_full - 1/2) /
    factor + 1/2 in pixels, with NDC y up and pixel rows down (hence oy's sign).  Where
    factor does not divide the size the AO image reaches past the full one; every AO
    texel's sample point still lies inside it.  (1, 1, 0, 0) at factor 1.  The layer-2
    peel renders with it (PeelPass; tests/cpu/test_settings_camera.py::
    test_ao_resolution_clip_puts_each_ao_texel_on_its_source_texel checks the map,
    tests/gpu/test_layers.py::test_low_resolution_peel_samples_layer_one_texels the
    rasterised result)."""
    f = int(factor)
    lw, lh = -(-width // f), -(-height // f)
    sx, sy = width / (f * lw), height / (f * lh)
    return sx, sy, (width + f - 1) / (f * lw) - 1.0, 1.0 - (height + f - 1) / (f * lh)


def camera_block(camera: Camera, origin=None, factor: int = 1) -> bytes:
    """The `Camera` uniform of wgsl/gbuffer.wgsl: view, proj_zo (reversed Z), proj_gl.
    `origin` (float64, world) is the point the uploaded vertices are relative to: it
    is folded into the view matrix in float64, so only camera-relative coordinates
    reach float32.  `factor` > 1: proj_zo rasterises at the AO resolution instead
    (ao_resolution_clip, folded in in float64; its z and w rows, so the depths, stay)."""
    # Any: pyglm's stubs type dmat4 * dmat4 differently from one release to the next; it is a dmat4
    view: Any = camera.view_matrix()
    if origin is not None:
        o = np.asarray(origin, np.float64)
        view = view * glm.translate(glm.dvec3(float(o[0]), float(o[1]), float(o[2])))
    proj = proj_reversed_z(camera)
    if factor > 1:
        sx, sy, ox, oy = ao_resolution_clip(camera.width, camera.height, factor)
        m = np.array(proj, np.float64)  # maths layout: rows x, y, z, w of clip space
        m[0], m[1] = sx * m[0] + ox * m[3], sy * m[1] + oy * m[3]
        proj = glm_mat4(m)
    return b"".join(mat4_bytes(m) for m in (view, proj, camera.proj_gl()))


def aabb_in_frustum(bounds, camera: Camera) -> bool:
    """False only when the box (2, 3) lies wholly outside one plane of the camera's
    clip volume (WebGPU: -w <= x, y <= w, 0 <= z <= w); conservative, so a part that
    may cover a pixel is always drawn (tests/gpu/test_effects.py, culling tests)."""
    lo, hi = np.asarray(bounds, np.float64)
    corners = np.array(
        [[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2], 1.0] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    # the rasterizer's (reversed-Z) matrix, so the test agrees with what is drawn near far
    m = np.array(proj_reversed_z(camera), np.float64) @ camera.view_np()
    c = corners @ m.T
    x, y, z, w = c.T
    outside = np.all(x < -w) or np.all(x > w) or np.all(y < -w) or np.all(y > w) or np.all(z < 0) or np.all(z > w)
    return not outside
