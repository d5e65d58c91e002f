"""HBAO in a pygfx scene, rendered offscreen: before / after side by side.

    python examples/pygfx_hbao.py [--out out/pygfx_before_after.png] [--size 480 360]

It writes where --out says (default: out/pygfx_before_after.png under the current
folder, the folder made if needed); the README's picture is made with
--out docs/img/pygfx_before_after.png.

Needs pygfx (from the clone: pip install '.[pygfx]').  The pass is one line:
    renderer.effect_passes = [HBAOPass(camera, radius=0.5), *renderer.effect_passes]
"""

from __future__ import annotations

import argparse
import os

import imageio.v3 as iio
import numpy as np
import pygfx as gfx
from rendercanvas.offscreen import RenderCanvas

from hbao_wgpu import Settings
from hbao_wgpu.integrations.pygfx import HBAOPass


def scene() -> gfx.Scene:
    """A floor, a back wall, a box, a sphere and a torus knot, lit."""
    s = gfx.Scene()
    white = gfx.MeshStandardMaterial(color="#dddddd")
    floor = gfx.Mesh(gfx.plane_geometry(8, 8), white)
    floor.local.rotation = (-0.7071068, 0, 0, 0.7071068)  # the xy plane turned to y = 0
    wall = gfx.Mesh(gfx.plane_geometry(8, 4), white)
    wall.local.position = (0, 2, -2)
    box = gfx.Mesh(gfx.box_geometry(1, 1, 1), gfx.MeshStandardMaterial(color="#cc7744"))
    box.local.position = (-1.2, 0.5, -1.2)
    ball = gfx.Mesh(gfx.sphere_geometry(0.6, 48, 32), gfx.MeshStandardMaterial(color="#5588cc"))
    ball.local.position = (0.9, 0.6, -0.6)
    knot = gfx.Mesh(gfx.torus_knot_geometry(0.35, 0.12, 128, 16), gfx.MeshStandardMaterial(color="#77bb66"))
    knot.local.position = (0.0, 0.5, 0.6)
    s.add(floor, wall, box, ball, knot, gfx.AmbientLight(intensity=0.6))
    light = gfx.DirectionalLight(intensity=2.0)
    light.local.position = (2, 4, 3)
    s.add(light)
    return s


def camera(size) -> gfx.PerspectiveCamera:
    cam = gfx.PerspectiveCamera(50, size[0] / size[1], depth_range=(0.1, 50))
    cam.local.position = (2.2, 2.4, 4.2)
    cam.look_at((0, 0.4, -0.6))
    return cam


def render(size, with_ao: bool, settings: Settings | None = None) -> np.ndarray:
    """The scene at size (w, h), RGBA uint8, with or without the HBAO pass."""
    canvas = RenderCanvas(size=size, pixel_ratio=1)
    renderer = gfx.renderers.WgpuRenderer(canvas, pixel_ratio=1)
    cam, s = camera(size), scene()
    if with_ao:
        renderer.effect_passes = [HBAOPass(cam, settings, radius=0.5), *renderer.effect_passes]
    canvas.request_draw(lambda: renderer.render(s, cam))
    return np.asarray(canvas.draw())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("out", "pygfx_before_after.png"), help="the PNG to write")
    ap.add_argument("--size", type=int, nargs=2, default=(480, 360), metavar=("W", "H"))
    ap.add_argument("--preset", default="high", help="hbao_wgpu quality preset (low, medium, high, ultra)")
    args = ap.parse_args(argv)
    size = tuple(args.size)
    settings = Settings.preset(args.preset, strength=1.5)
    before, after = render(size, False), render(size, True, settings)
    if os.path.dirname(args.out):
        os.makedirs(os.path.dirname(args.out), exist_ok=True)
    iio.imwrite(args.out, np.concatenate([before, after], axis=1)[..., :3])
    print(f"wrote {args.out} (left: pygfx, right: pygfx + HBAOPass, preset {args.preset!r})")


if __name__ == "__main__":
    main()
