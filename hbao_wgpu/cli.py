"""Command line: `hbao-wgpu render [MESH] [options]`."""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time

import numpy as np

from .settings import Settings, fields_for_cli


def _atomic_write(path: str, ext: str, write) -> None:
    """Call write(tmp_path) on a temporary file beside `path`, then rename it onto
    `path`: readers (and an interrupted run) never see a half-written file."""
    tmp = f"{path}.tmp{os.getpid()}-{threading.get_ident()}{ext}"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_png(path: str, ao: np.ndarray, bits: int = 8) -> None:
    """Write AO (H, W) in [0, 1] as a grey 8- or 16-bit PNG, atomically."""
    import imageio.v3 as iio

    scale, dtype = (255, np.uint8) if bits == 8 else (65535, np.uint16)
    img = np.round(np.clip(ao, 0, 1) * scale).astype(dtype)
    _atomic_write(path, ".png", lambda tmp: iio.imwrite(tmp, img))


def write_npy(path: str, arr: np.ndarray) -> None:
    """np.save, atomically."""
    _atomic_write(path, ".npy", lambda tmp: np.save(tmp, arr))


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
    preset = getattr(args, "preset", None)  # --preset (render): the flags given override it
    return Settings.preset(preset, **kw) if preset else Settings(**kw)


def _render(args) -> int:
    from . import Camera, demo_camera, demo_scene
    from .gpu import default_renderer

    if args.mesh is not None and str(args.mesh).lower().endswith(".toml"):
        return _render_scene_file(args)
    args.out = args.out or "ao.png"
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


def _render_scene_file(args) -> int:
    """`hbao-wgpu render scene.toml`: one PNG per camera of the scene file; settings
    flags given on the command line override the file's [settings]; --out (a pattern,
    may hold {camera}) overrides the file's output."""
    from .gpu import default_renderer
    from .scenefile import load_scene, output_path, render_scene, settings_from_table

    scene = load_scene(args.mesh)
    cli = {name: getattr(args, name) for name, _, _ in fields_for_cli() if getattr(args, name) is not None}
    from .settings import PRESETS
    preset = PRESETS[args.preset] if getattr(args, "preset", None) else {}  # file < --preset < other flags
    settings = settings_from_table({**scene.settings_table, **preset, **cli}, "[settings] + command line")
    if args.out:
        scene.outputs = [output_path(args.out, n, len(scene.cameras), os.getcwd()) for n, _ in scene.cameras]
    r = default_renderer()
    for name, png, res in render_scene(scene, r, settings):
        t = res.times_ms
        gpu = f"; GPU ms gbuffer {t['gbuffer']:.1f}, hbao {t['hbao']:.1f}, blur {t['blur']:.1f}" if t else ""
        print(f"wrote {png} (camera {name}, {res.ao.shape[1]}x{res.ao.shape[0]}, "
              f"{res.draws}/{len(scene.meshes)} meshes drawn{gpu}; passes: {', '.join(res.passes)})")
    return 0


def _parse_floats(text: str):
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")


def _batch(args) -> int:
    import signal

    from .batch import OrbitViews, run_batch

    settings = settings_from_args(args)
    views = args.cameras if args.cameras else OrbitViews(args.views, args.elevations or (25.0,),
                                                         args.distance, args.fov)
    # SIGTERM stops like Ctrl-C: finished items are recorded, the rerun resumes.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        s = run_batch(args.inputs, views, args.out, settings, width=args.width, height=args.height,
                      png=args.png, png_bits=args.bits, npy=args.npy, gbuffer=args.gbuffer,
                      resume=args.resume, dask=args.dask, quiet=args.quiet, throttle_s=args.throttle,
                      recursive=args.recursive)
    except KeyboardInterrupt as e:
        s = e.args[0] if e.args and isinstance(e.args[0], dict) else None
        print("hbao-wgpu batch: interrupted" + (f"; {s['ok']}/{s['total']} items complete, "
              f"run the same command again to resume (manifest: {s['manifest']})" if s else ""), file=sys.stderr)
        return 130
    if not args.quiet or s["failed"]:
        a = s["adapter"] or {}
        print(f"batch: {s['total']} items: {s['ok']} ok ({s['skipped']} already complete, "
              f"{s['rendered']} rendered this run), {s['failed']} failed; "
              f"{s['wall_s']:.1f} s, {s['items_per_s'] or 0:.2f} items/s"
              + (f"; adapter: {a.get('device')} ({a.get('adapter_type')}, {a.get('backend_type')})" if a else ""))
    if s["failed"]:
        print(f"hbao-wgpu batch: {s['failed']} item(s) failed; see {s['manifest']} "
              f"(records with \"status\": \"failed\" carry the error), e.g.:", file=sys.stderr)
        shown = {}
        for f in s["failed_items"]:
            shown.setdefault((f["mesh"], f["error"]), []).append(f["id"])
        for (mesh, err), ids in list(shown.items())[:5]:
            print(f"  {mesh} ({len(ids)}+ item(s), e.g. {ids[0]}): {err}", file=sys.stderr)
        return 1
    return 0


def _add_batch_parser(sub) -> None:
    p = sub.add_parser("batch", help="render AO for many meshes x views offscreen (resumable; manifest.jsonl)",
                       description="Render AO for every (mesh, view) pair. Rerunning the same command "
                                   "skips items already complete (resume). Exit status 1 if any item failed.")
    p.add_argument("inputs", nargs="+", help="mesh folders, globs (quote them), mesh files, or list files "
                                             "(one mesh path a line)")
    p.add_argument("--out", required=True, help="output folder (files, manifest.jsonl, summary.json)")
    p.add_argument("--recursive", action="store_true", help="search input folders recursively")
    v = p.add_argument_group("views")
    v.add_argument("--cameras", default=None, help="camera list JSON (absolute eye/target or orbit "
                                                    "azimuth/elevation entries); overrides --views")
    v.add_argument("--views", type=int, default=8, help="orbit cameras per mesh around its bounding sphere (default 8)")
    v.add_argument("--elevations", type=_parse_floats, default=None,
                   help="orbit elevations in degrees, comma-separated, cycled over the views (default 25)")
    v.add_argument("--distance", type=float, default=2.5, help="orbit distance, bounding radii (default 2.5)")
    v.add_argument("--fov", type=float, default=50.0, help="vertical field of view, degrees (default 50)")
    v.add_argument("--width", type=int, default=256)
    v.add_argument("--height", type=int, default=256)
    o = p.add_argument_group("outputs")
    o.add_argument("--png", default=True, action=argparse.BooleanOptionalAction, help="write <id>.png (default on)")
    o.add_argument("--bits", type=int, choices=(8, 16), default=8, help="PNG bit depth")
    o.add_argument("--npy", action="store_true", help="write <id>.npy (float32 AO)")
    o.add_argument("--gbuffer", action="store_true", help="write <id>.gbuffer.npy (H, W, 4: view normal, depth)")
    r = p.add_argument_group("run")
    r.add_argument("--resume", default=True, action=argparse.BooleanOptionalAction,
                   help="skip items already complete (default on; --no-resume renders all again)")
    r.add_argument("--quiet", action="store_true", help="no progress output (errors and the failure summary still go to stderr)")
    r.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run on Dask distributed: a scheduler address, or local:N for a local cluster of N workers")
    r.add_argument("--throttle", type=float, default=0.0, help="pause after each item, seconds (demos of interruption)")
    _add_settings_args(p)
    p.set_defaults(func=_batch)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hbao-wgpu", description="Horizon-based ambient occlusion on the GPU (wgpu).")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("render", help="render AO of a mesh, a scene file (.toml) or the built-in demo scene to PNG")
    p.add_argument("mesh", nargs="?", default=None,
                   help="mesh file (OBJ, PLY, STL, GLB...) or scene file (.toml, one PNG per camera); none: the demo scene")
    p.add_argument("--out", default=None,
                   help="output PNG path (default ao.png; for a scene file: the file's output, {camera} = camera name)")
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
    p.add_argument("--preset", default=None, type=str.lower, choices=("low", "medium", "high", "ultra", "custom"),
                   help="quality preset (README: Accuracy and cost); settings flags given as well override it")
    _add_settings_args(p)
    p.set_defaults(func=_render)
    _add_batch_parser(sub)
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
