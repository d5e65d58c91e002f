"""Pictures for docs/effects.md: each effect on and off on the demo scene.

    PYTHONPATH=. python docs/scripts/effect_pictures.py [--size 192] [--out FOLDER]

(PYTHONPATH=. only where the package is not installed.)  Writes
docs/img/effects_<effect>.png (atomically): the effect ON (left) and OFF (right), side by
side with a 4-pixel grey gap.  Noise-related effects (rotate, jitter, noise) are shown
without blur, so the sampling pattern they change is visible; the blur pictures show
the blurred AO.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import hbao_wgpu as hb
from hbao_wgpu.files import atomic_write

IMG = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "img"))
RAW = hb.Settings(blur="none", directions=4)  # 4 directions: the per-pixel noise shows best
# effect -> (settings ON, settings OFF)
PICTURES = {
    "rotate": (RAW, RAW.replace(rotate=False)),
    "jitter": (RAW, RAW.replace(jitter=False)),
    "noise": (RAW, RAW.replace(noise="white")),  # blue noise vs white noise
    "snap": (hb.Settings(blur="none"), hb.Settings(blur="none", snap=False)),
    "attenuation": (hb.Settings(blur="none"), hb.Settings(blur="none", attenuation=False)),
    "estimator": (hb.Settings(blur="none", estimator="gtao"), hb.Settings(blur="none")),  # gtao | hbao
    "blur_gaussian": (hb.Settings(blur="gaussian", blur_passes=2), hb.Settings(blur="none")),
    "blur_gaussian_wide": (hb.Settings(blur="gaussian_wide", blur_passes=4), hb.Settings(blur="none")),
    "blur_bilateral": (hb.Settings(blur="bilateral", blur_passes=4), hb.Settings(blur="gaussian_wide", blur_passes=4)),
}


def main(argv=None):
    import imageio.v3 as iio

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=192, help="picture side, pixels (default 192)")
    ap.add_argument("--out", default=IMG, help=f"folder to write into (default {IMG})")
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    mesh, cam = hb.demo_scene(), hb.demo_camera(args.size, args.size)
    gap = np.full((args.size, 4), 128, np.uint8)
    for name, (on, off) in PICTURES.items():
        imgs = [np.round(np.clip(hb.render_ao(mesh, cam, s), 0, 1) * 255).astype(np.uint8) for s in (on, off)]
        path = os.path.join(args.out, f"effects_{name}.png")
        pair = np.concatenate([imgs[0], gap, imgs[1]], axis=1)
        atomic_write(path, lambda tmp, pair=pair: iio.imwrite(tmp, pair), ".png")
        print("wrote", os.path.normpath(path))


if __name__ == "__main__":
    main()
