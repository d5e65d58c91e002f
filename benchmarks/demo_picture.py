"""The README's demo pictures: docs/img/demo_passes.png (G-buffer normals, raw HBAO,
blurred HBAO side by side) and docs/img/demo_ao.png, the demo scene at 512x384."""

from __future__ import annotations

import os

import imageio.v3 as iio
import numpy as np

import hbao_wgpu as hb

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "img")


def to8(a):
    return np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)


def main() -> int:
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    res = hb.render(hb.demo_scene(), hb.demo_camera(512, 384), intermediates=True)
    fg = (np.sum(res.gbuffer[..., :3] ** 2, -1) > 0.25)[..., None]
    normals = np.where(fg, res.gbuffer[..., :3] * 0.5 + 0.5, 0.15)
    grey = lambda a: np.repeat(to8(a)[..., None], 3, axis=-1)
    os.makedirs(OUT, exist_ok=True)
    iio.imwrite(os.path.join(OUT, "demo_passes.png"), np.concatenate([to8(normals), grey(res.raw_ao), grey(res.ao)], 1))
    iio.imwrite(os.path.join(OUT, "demo_ao.png"), to8(res.ao))
    print(f"wrote {OUT}/demo_passes.png and demo_ao.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
