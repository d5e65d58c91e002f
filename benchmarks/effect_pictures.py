"""Pictures for docs/effects.md: each effect on and off on the demo scene.

    XDG_RUNTIME_DIR=/tmp python benchmarks/effect_pictures.py [--size 192]

Writes docs/img/effects_<effect>.png: the effect ON (left) and OFF (right), side by
side with a 4-pixel grey gap.  Noise-related effects (rotate, jitter, noise) are shown
without blur, so the sampling pattern they change is visible; the blur pictures show
the blurred AO.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import hbao_wgpu as hb  # noqa: E402

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "img")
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

    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=192)
    args = ap.parse_args(argv)
    mesh, cam = hb.demo_scene(), hb.demo_camera(args.size, args.size)
    os.makedirs(OUT, exist_ok=True)
    gap = np.full((args.size, 4), 128, np.uint8)
    for name, (on, off) in PICTURES.items():
        imgs = [np.round(np.clip(hb.render_ao(mesh, cam, s), 0, 1) * 255).astype(np.uint8) for s in (on, off)]
        path = os.path.join(OUT, f"effects_{name}.png")
        iio.imwrite(path, np.concatenate([imgs[0], gap, imgs[1]], axis=1))
        print("wrote", os.path.normpath(path))


if __name__ == "__main__":
    main()
