"""Command line: `hbao-wgpu render [MESH] [options]`."""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from .settings import Settings, fields_for_cli


def write_png(path: str, ao: np.ndarray, bits: int = 8) -> None:
    """Write AO (H, W) in [0, 1] as a grey PNG, atomically (temporary file, then rename)."""
    import imageio.v3 as iio

    scale, dtype = (255, np.uint8) if bits == 8 else (65535, np.uint16)
    img = np.round(np.clip(ao, 0, 1) * scale).astype(dtype)
    tmp = f"{path}.tmp{os.getpid()}.png"
    try:
        iio.imwrite(tmp, img)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_npy(path: str, arr: np.ndarray) -> None:
    """np.save, atomically."""
    tmp = f"{path}.tmp{os.getpid()}.npy"
    try:
        np.save(tmp, arr)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _parse_vec(text: str):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    return tuple(v)


def _add_settings_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("HBAO settings (defaults in the README's settings table)")
    for name, typ, help_ in fields_for_cli():
        flag = "--" + name.replace("_", "-")
        if typ is bool:
            g.add_argument(flag, dest=name, default=None, action=argparse.BooleanOptionalAction, help=help_)
        else:
            g.add_argument(flag, dest=name, type=typ, default=None, help=help_)


def settings_from_args(args) -> Settings:
    kw = {name: getattr(args, name) for name, _, _ in fields_for_cli() if getattr(args, name) is not None}
    return Settings(**kw)


def _render(args) -> int:
    from . import Camera, demo_camera, demo_scene
    from .gpu import default_renderer

    settings = settings_from_args(args)
    if args.mesh is None:
        scene, camera = demo_scene(), demo_camera(args.width, args.height)
        what = "built-in demo scene"
    else:
        from .scene import to_soup
        scene = to_soup(args.mesh)
        if args.eye is None:
            lo, hi = scene.bounds
            center, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2) or 1.0
            camera = Camera.orbit(center, 2.5 * radius, args.azimuth, args.elevation,
                                  fov_y_deg=args.fov, width=args.width, height=args.height)
        else:
            camera = Camera(eye=args.eye, target=args.target or (0, 0, 0), fov_y_deg=args.fov,
                            near=args.near or 0.1, far=args.far or 100.0, width=args.width, height=args.height)
        what = args.mesh
    r = default_renderer()
    t0 = time.perf_counter()
    res = r.render(scene, camera, settings, intermediates=bool(args.npy_gbuffer))
    write_png(args.out, res.ao, args.bits)
    print(f"wrote {args.out} ({camera.width}x{camera.height}, {what})")
    if args.npy:
        write_npy(args.npy, res.ao)
        print(f"wrote {args.npy}")
    if args.npy_gbuffer:
        write_npy(args.npy_gbuffer, res.gbuffer)
        print(f"wrote {args.npy_gbuffer}")
    info = r.adapter_info
    print(f"adapter: {info.get('device')} ({info.get('adapter_type')}, {info.get('backend_type')})")
    if res.times_ms:
        t = res.times_ms
        print(f"GPU time: gbuffer {t['gbuffer']:.2f} ms, hbao {t['hbao']:.2f} ms, blur {t['blur']:.2f} ms "
              f"(first call includes shader compilation)")
    print(f"wall time: {(time.perf_counter() - t0) * 1e3:.1f} ms; passes: {', '.join(res.passes)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hbao-wgpu", description="Horizon-based ambient occlusion on the GPU (wgpu).")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("render", help="render AO of a mesh (or the built-in demo scene) to a PNG")
    p.add_argument("mesh", nargs="?", default=None, help="mesh file (OBJ, PLY, STL, GLB...); none: the demo scene")
    p.add_argument("--out", default="ao.png", help="output PNG path (default ao.png)")
    p.add_argument("--npy", default=None, help="also write the AO as float32 .npy here")
    p.add_argument("--npy-gbuffer", default=None, help="also write the G-buffer (H, W, 4) .npy here")
    p.add_argument("--bits", type=int, choices=(8, 16), default=8, help="PNG bit depth")
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--height", type=int, default=512)
    p.add_argument("--fov", type=float, default=50.0, help="vertical field of view, degrees")
    p.add_argument("--eye", type=_parse_vec, default=None, help="camera position x,y,z (default: orbit)")
    p.add_argument("--target", type=_parse_vec, default=None, help="camera target x,y,z")
    p.add_argument("--near", type=float, default=None)
    p.add_argument("--far", type=float, default=None)
    p.add_argument("--azimuth", type=float, default=35.0, help="orbit azimuth, degrees")
    p.add_argument("--elevation", type=float, default=25.0, help="orbit elevation, degrees")
    _add_settings_args(p)
    p.set_defaults(func=_render)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as e:
        print(f"hbao-wgpu: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
