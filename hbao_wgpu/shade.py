"""A simple lit picture from AO and the G-buffer, so the shape is easy to see:
`shade(ao, gbuffer)` = AO x (AMBIENT + (1 - AMBIENT) x max(0, n . L)) with a fixed
view-space light L from the upper left, in front of the object; background white.
The CLI writes it with `render --shade`."""

from __future__ import annotations

import numpy as np

#: The light's direction in view space (OpenGL: +x right, +y up, +z towards the
#: camera), from the upper left and in front, normalised.
LIGHT = np.array([-0.4, 0.6, 0.7]) / np.linalg.norm([-0.4, 0.6, 0.7])
#: The share of light that reaches every surface whatever its orientation, so the
#: sides facing away from the light keep their AO visible instead of going black.
AMBIENT = 0.3
BACKGROUND = 1.0


def shade(ao, gbuffer) -> np.ndarray:
    """(H, W) float32 in [0, 1]: AO times a Lambert term of the view-space normals in
    `gbuffer` (H, W, 4; a zero normal marks background, which is BACKGROUND).  ao:
    (H, W) in [0, 1].  Wrong shapes are a ValueError naming both."""
    ao = np.asarray(ao, np.float64)
    g = np.asarray(gbuffer, np.float64)
    if ao.ndim != 2 or g.shape != (*ao.shape, 4):
        raise ValueError(
            f"shade needs ao (H, W) and a gbuffer (H, W, 4) of the same size, got {ao.shape} and {g.shape}"
        )
    n = g[..., :3]
    length = np.linalg.norm(n, axis=-1)
    fg = length > 0
    lambert = np.clip((n @ LIGHT) / np.where(fg, length, 1.0), 0.0, 1.0)
    lit = np.clip(ao, 0.0, 1.0) * (AMBIENT + (1.0 - AMBIENT) * lambert)
    return np.where(fg, lit, BACKGROUND).astype(np.float32)
