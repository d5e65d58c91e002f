"""The README's demo pictures: docs/img/demo_passes.png (G-buffer normals, raw HBAO,
blurred HBAO side by side) and docs/img/demo_ao.png, the demo scene at 512x384.

    PYTHONPATH=. python docs/scripts/demo_picture.py [--out FOLDER] [--width W --height H]

(PYTHONPATH=. only where the package is not installed.)  Each file is written
atomically.
"""

from __future__ import annotations

import argparse
import os

import imageio.v3 as iio
import numpy as np

import hbao_wgpu as hb
from hbao_wgpu.files import atomic_write

IMG = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "img"))


def to8(a):
    return np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=IMG, help=f"folder to write into (default {IMG})")
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--height", type=int, default=384)
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    res = hb.render(hb.demo_scene(), hb.demo_camera(args.width, args.height), intermediates=True)
    fg = (np.sum(res.gbuffer[..., :3] ** 2, -1) > 0.25)[..., None]
    normals = np.where(fg, res.gbuffer[..., :3] * 0.5 + 0.5, 0.15)
    grey = lambda a: np.repeat(to8(a)[..., None], 3, axis=-1)
    pictures = {
        "demo_passes.png": np.concatenate([to8(normals), grey(res.raw_ao), grey(res.ao)], 1),
        "demo_ao.png": to8(res.ao),
    }
    for name, img in pictures.items():
        path = os.path.join(args.out, name)
        atomic_write(path, lambda tmp, img=img: iio.imwrite(tmp, img), ".png")
        print("wrote", os.path.normpath(path))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
