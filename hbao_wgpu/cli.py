"""Command line: `hbao-wgpu render [MESH] [options]`."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
import time
from typing import TYPE_CHECKING

from .files import check_extension, check_outputs, naming, write_npy, write_png
from .framing import SCENE_RADIUS_FRACTION, bounding_radius, frame_bounds, radius_defaults, resolve_radius
from .settings import Settings, fields_for_cli

if TYPE_CHECKING:
    from .gpu import AOResult


def _parse_vec(text: str):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    return tuple(v)


def _add_settings_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group(
        "HBAO settings",
        "Defaults in the README's settings table, except the radius: with a mesh (render, batch) "
        f"no --radius means --radius {SCENE_RADIUS_FRACTION:g} --radius-unit scene, a fraction of the "
        "bounding radius of the framed box (the mesh without a large flat ground; docs/scenefile.md). "
        "--radius alone is in view units; add --radius-unit scene to make it a fraction.",
    )
    for name, typ, help_ in fields_for_cli():
        flag = "--" + name.replace("_", "-")
        if typ is bool:
            g.add_argument(flag, dest=name, default=None, action=argparse.BooleanOptionalAction, help=help_)
        else:
            g.add_argument(flag, dest=name, type=typ, default=None, help=help_)


def _settings_flags(args) -> dict:
    """The settings given as command-line flags (not the ones left at None)."""
    return {name: getattr(args, name) for name, _, _ in fields_for_cli() if getattr(args, name) is not None}


def settings_from_args(args, relative: bool = True) -> Settings:
    """The settings of the flags (over --preset, if given).  relative: no --radius means
    a 'scene' radius (framing.radius_defaults; docs/scenefile.md, "Radius"); the demo
    passes False so that its picture stays the one it always was (0.5 view units)
    unless --radius-unit is given."""
    kw = _settings_flags(args)
    if relative or "radius_unit" in kw:
        kw = radius_defaults(kw)
    preset = getattr(args, "preset", None)  # --preset (render): the flags given override it
    return Settings.preset(preset, **kw) if preset else Settings(**kw)


def _render(args) -> int:
    from .gpu import default_renderer

    if args.mesh is not None and str(args.mesh).lower().endswith(".toml"):
        return _render_scene_file(args)
    args.out = args.out or "ao.png"
    args.width, args.height = (_image_side(f"--{n}", getattr(args, n)) for n in ("width", "height"))
    _check_render_outputs(args)
    settings = settings_from_args(args, relative=args.mesh is not None)
    from . import demo_scene
    from .scene import to_soup

    scene = to_soup(demo_scene() if args.mesh is None else args.mesh)
    # The orbit camera looks at the framed box, and a 'scene' radius is a fraction of it,
    # so a large ground plate neither shrinks the object nor blows the radius up
    # (tests/integration/test_framing.py).
    box = frame_bounds(scene)
    camera, what = _render_camera(args, box)
    settings = resolve_radius(settings, box)
    r = default_renderer()
    t0 = time.perf_counter()
    with compile_notice(r):
        res = r.render(scene, camera, settings, intermediates=bool(args.npy_gbuffer or args.shade))
    _write_render(args, res)
    proj = {"orthographic": ", orthographic", "perspective": ", intrinsics" if camera.intrinsics else ""}[camera.kind]
    print(f"wrote {args.out} ({camera.width}x{camera.height}, {what}{proj}{', AO x light' if args.shade else ''})")
    print(f"AO radius: {res.radius:.4g} view units (framed bounding radius {bounding_radius(box):.4g})")
    for path in (args.npy, args.npy_gbuffer):
        if path:
            print(f"wrote {path}")
    _print_timing(r, res, t0)
    return 0


def _image_side(flag: str, v) -> int:
    """--width / --height: 512 when not given; 0 or less is an error, as in `batch` and
    Camera (it wrote a 512-pixel side: tests/cpu/test_reliability_26.py::test_cli_size_0_is_refused)."""
    from .camera import MAX_SIDE
    from .checks import integer

    return 512 if v is None else integer(flag, v, 1, MAX_SIDE)


@contextlib.contextmanager
def compile_notice(r, after_s: float = 1.0, stream=None):
    """Around a process's first renders: if after `after_s` seconds the renderer is
    still new (no pipeline built before) or building pipelines, one line on stderr says
    that the shaders are compiling, and a second one how long it all took, so a pause
    of seconds is not taken for a hang.  A warm renderer's slow render says nothing."""
    stream = stream or sys.stderr
    start, t0 = r.pipeline_builds, time.perf_counter()
    done, said = threading.Event(), threading.Event()

    def watch():
        if not done.wait(after_s) and (start == 0 or r.pipeline_builds > start):
            print("hbao-wgpu: compiling shaders (the first render of a process)...", file=stream, flush=True)
            said.set()

    watcher = threading.Thread(target=watch, name="hbao-compile-notice", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()
        if said.is_set():
            built = r.pipeline_builds - start
            print(f"hbao-wgpu: {built} pipelines compiled; done in {time.perf_counter() - t0:.1f} s", file=stream)


def _render_camera(args, box):
    """(camera, what it shows): the demo's camera or the orbit around the framed box,
    with every camera flag given overriding it; --fov, --intrinsics or --ortho replace
    its projection, which is kept otherwise
    (tests/integration/test_cameras.py::test_cli_projections_match_the_library)."""
    from . import demo_camera
    from .camera_input import make_camera, projection_of

    if args.mesh is None:
        base, what = demo_camera(args.width, args.height), "built-in demo scene"
    else:
        base, what = _orbit_camera(args, box), args.mesh  # a box no camera frames: the mesh's error
    pose = {k: getattr(base, k) for k in ("eye", "target", "up", "near", "far")}
    pose.update({k: getattr(args, k) for k in ("eye", "target", "near", "far") if getattr(args, k) is not None})
    return make_camera(args.width, args.height, **pose, **(_projection_flags(args) or projection_of(base))), what


def _projection_flags(args) -> dict:
    """The projection the flags ask for ({} for none): --fov, --intrinsics (with
    --convention) or --ortho HALF_HEIGHT (argparse keeps them exclusive)."""
    if args.convention is not None and args.intrinsics is None:
        raise ValueError("--convention applies to --intrinsics FX,FY,CX,CY only; give --intrinsics too")
    if args.intrinsics is not None:
        table = dict(zip(("fx", "fy", "cx", "cy"), args.intrinsics, strict=True))
        return {"intrinsics": {**table, "convention": args.convention or "opencv"}}
    if args.ortho is not None:
        from .camera import ORTHO_RANGE
        from .checks import number

        # checked here: the Camera would name the half width it implies
        return {"ortho": {"half_height": number("--ortho HALF_HEIGHT", args.ortho, *ORTHO_RANGE, "world units")}}
    return {} if args.fov is None else {"fov_y_deg": args.fov}


def _write_render(args, res: AOResult) -> None:
    """The PNG (AO, or AO x light with --shade) and the .npy files asked for; an
    OSError names the file (test_cli_unwritable_output_is_a_clear_error).  `res` holds
    the G-buffer whenever --shade or --npy-gbuffer asks for it (`_render` renders
    with intermediates then)."""
    picture, gbuffer = res.ao, res.gbuffer
    if args.shade:
        from .shade import shade

        assert gbuffer is not None
        picture = shade(res.ao, gbuffer)
    writes = [(args.out, lambda p: write_png(p, picture, args.bits))]
    if args.npy:
        writes.append((args.npy, lambda p: write_npy(p, res.ao)))
    if args.npy_gbuffer:
        assert gbuffer is not None
        writes.append((args.npy_gbuffer, lambda p: write_npy(p, gbuffer)))
    for path, write in writes:
        try:
            write(path)
        except OSError as e:
            raise naming(path, e) from e


def _print_timing(r, res, t0: float) -> None:
    """The adapter, the GPU time of each pass that ran (times_ms has no 'blur' without
    a blur) and the wall time since t0."""
    info = r.adapter_info
    kind = f"{info.get('adapter_type')}, {info.get('backend_type')}, {r.reads} texture reads"
    print(f"adapter: {info.get('device')} ({kind})")
    if res.times_ms:
        times = ", ".join(f"{name} {ms:.2f} ms" for name, ms in res.times_ms.items())
        print(f"GPU time: {times} (first call includes shader compilation)")
    print(f"wall time: {(time.perf_counter() - t0) * 1e3:.1f} ms; passes: {', '.join(res.passes)}")


def _orbit_camera(args, bounds):
    """The orbit camera framing a mesh's framed box (framing.frame_bounds;
    Camera.around_bounds, 2.5 bounding radii).  A box no camera can frame (a garbled
    file's coordinates near 1e38) is the mesh's problem and is reported as such
    (tests/integration/test_cli.py::test_mesh_no_camera_can_frame_is_a_mesh_error)."""
    from .camera import Camera

    kw = dict(distance=2.5, center=args.target, width=args.width, height=args.height)
    try:
        return Camera.around_bounds(bounds, args.azimuth, args.elevation, **kw)
    except ValueError as e:
        lo, hi = bounds
        raise ValueError(
            f"mesh {args.mesh}: no camera can frame its bounding box {lo.tolist()} .. {hi.tolist()} "
            f"(the file may be garbled): {e}"
        ) from None


def _check_render_outputs(args) -> None:
    """Before any rendering: --out ends in .png, --npy and --npy-gbuffer in .npy, and no
    output is the input mesh or another output (a render must not destroy what it reads;
    tests/integration/test_cli.py::test_outputs_never_overwrite_inputs)."""
    outputs = [("--out", args.out, ".png"), ("--npy", args.npy, ".npy"), ("--npy-gbuffer", args.npy_gbuffer, ".npy")]
    outputs = [(flag, path, ext) for flag, path, ext in outputs if path is not None]
    for flag, path, ext in outputs:
        check_extension(flag, path, ext)
    inputs = [("input mesh", args.mesh)] if args.mesh is not None else []
    check_outputs([(flag, path) for flag, path, _ in outputs], inputs)


def _flag_given(v) -> bool:
    """A flag left at its default is None (or False, a store_true flag); a 0 is given
    (`0 in (None, False)` is true, so --width 0 was ignored with a scene file)."""
    return v is not None and v is not False


def _render_scene_file(args) -> int:
    """`hbao-wgpu render scene.toml`: one PNG per camera of the scene file; settings
    flags given on the command line override the file's [settings]; --out (a pattern,
    may hold {camera}) overrides the file's output."""
    from .gpu import default_renderer
    from .scenefile import load_scene, output_paths, settings_from_table

    # The file decides resolution, cameras and outputs; a flag that would be ignored is an error.
    fixed = {
        "width": "resolution",
        "height": "resolution",
        "eye": "[[camera]]",
        "target": "[[camera]]",
        "near": "[[camera]]",
        "far": "[[camera]]",
        "fov": "[[camera]]",
        "intrinsics": "[[camera]]",
        "convention": "[[camera]]",
        "ortho": "[[camera]]",
        "npy": "output",
        "npy_gbuffer": "output",
        "shade": "output",
    }
    given = [f"--{k.replace('_', '-')}" for k in fixed if _flag_given(getattr(args, k, None))]
    given += [
        f"--{k}" for k, default in (("bits", 8), ("azimuth", 35.0), ("elevation", 25.0)) if getattr(args, k) != default
    ]
    if given:
        raise ValueError(
            f"{', '.join(given)} cannot be used with a scene file: set the resolution, "
            "cameras and output in the file (allowed with a scene file: --out, --preset "
            "and the settings flags)"
        )
    scene = load_scene(args.mesh)
    cli = _settings_flags(args)
    from .settings import PRESETS

    preset = PRESETS[args.preset] if getattr(args, "preset", None) else {}  # file < --preset < other flags
    settings = settings_from_table({**scene.settings_table, **preset, **cli}, "[settings] + command line")
    if args.out:
        # --out is the user's own path: its outputs stay in the folder it names (above any
        # {camera}), where only the file's camera names are substituted.
        pattern = os.path.abspath(args.out)
        root = os.path.dirname(pattern.split("{camera}")[0])
        names = [n for n, _ in scene.cameras]
        scene.outputs = output_paths(os.path.relpath(pattern, root), names, root, "--out", scene.sources)
    r = default_renderer()
    with compile_notice(r):
        _render_cameras(scene, r, settings)
    return 0


def _render_cameras(scene, r, settings) -> None:
    """Render a scene file's cameras, one line for each PNG written."""
    from .scenefile import render_scene

    for name, png, res in render_scene(scene, r, settings):
        t = res.times_ms
        # times_ms holds only the passes that ran (no 'blur' without a blur)
        gpu = "; GPU ms " + ", ".join(f"{name} {ms:.1f}" for name, ms in t.items()) if t else ""
        print(
            f"wrote {png} (camera {name}, {res.ao.shape[1]}x{res.ao.shape[0]}, "
            f"{res.draws}/{len(scene.meshes)} meshes drawn{gpu}; passes: {', '.join(res.passes)})"
        )


def _parse_floats(text: str):
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


# run_batch's parameter -> the `batch` flag's dest that gives it (as given)
_BATCH_OPTIONS = {
    "width": "width",
    "height": "height",
    "png": "png",
    "png_bits": "bits",
    "npy": "npy",
    "gbuffer": "gbuffer",
    "contact_sheet": "contact_sheet",
    "resume": "resume",
    "dask": "dask",
    "quiet": "quiet",
    "throttle_s": "throttle",
    "recursive": "recursive",
}


def _batch(args) -> int:
    import signal

    from .batch import OrbitViews, run_batch
    from .batch.report import report_interrupted, report_summary

    settings = settings_from_args(args)
    views = (
        args.cameras if args.cameras else OrbitViews(args.views, args.elevations or (25.0,), args.distance, args.fov)
    )
    # SIGTERM stops like Ctrl-C: finished items are recorded, the rerun resumes.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    kw = {param: getattr(args, dest) for param, dest in _BATCH_OPTIONS.items()}
    try:
        s = run_batch(args.inputs, views, args.out, settings, item_timeout_s=args.item_timeout or None, **kw)
    except TypeError as e:  # a wrong type in the --cameras file (ValueError and OSError: main)
        print(f"hbao-wgpu: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        return report_interrupted(e.args[0] if e.args and isinstance(e.args[0], dict) else None)
    return report_summary(s, args.quiet)


def _add_batch_parser(sub) -> None:
    p = sub.add_parser(
        "batch",
        help="render AO for many meshes x views offscreen (resumable; manifest.jsonl)",
        description="Render AO for every (mesh, view) pair. Rerunning the same command "
        "skips items already complete (resume). Exit status 1 if any item failed.",
    )
    p.add_argument(
        "inputs", nargs="+", help="mesh folders, globs (quote them), mesh files, or list files (one mesh path a line)"
    )
    p.add_argument("--out", required=True, help="output folder (files, manifest.jsonl, summary.json)")
    p.add_argument("--recursive", action="store_true", help="search input folders recursively")
    _add_batch_views(p.add_argument_group("views"))
    _add_batch_outputs(p.add_argument_group("outputs"))
    _add_batch_run(p.add_argument_group("run"))
    _add_settings_args(p)
    p.set_defaults(func=_batch)


def _add_batch_views(v) -> None:
    v.add_argument(
        "--cameras",
        default=None,
        help="camera list JSON (absolute eye/target or orbit azimuth/elevation entries); overrides --views",
    )
    v.add_argument("--views", type=int, default=8, help="orbit cameras per mesh around its bounding sphere (default 8)")
    v.add_argument(
        "--elevations",
        type=_parse_floats,
        default=None,
        help="orbit elevations in degrees, comma-separated, cycled over the views (default 25)",
    )
    v.add_argument("--distance", type=float, default=2.5, help="orbit distance, bounding radii (default 2.5)")
    v.add_argument("--fov", type=float, default=50.0, help="vertical field of view, degrees (default 50)")
    v.add_argument("--width", type=int, default=256)
    v.add_argument("--height", type=int, default=256)


def _add_batch_outputs(o) -> None:
    o.add_argument("--png", default=True, action=argparse.BooleanOptionalAction, help="write <id>.png (default on)")
    o.add_argument("--bits", type=int, choices=(8, 16), default=8, help="PNG bit depth")
    o.add_argument("--npy", action="store_true", help="write <id>.npy (float32 AO)")
    o.add_argument("--gbuffer", action="store_true", help="write <id>.gbuffer.npy (H, W, 4: view normal, depth)")
    o.add_argument(
        "--contact-sheet",
        default=True,
        action=argparse.BooleanOptionalAction,
        help="write contact_sheet.png and index.html at the end (default on)",
    )


def _add_batch_run(r) -> None:
    r.add_argument(
        "--resume",
        default=True,
        action=argparse.BooleanOptionalAction,
        help="skip items already complete (default on; --no-resume renders all again)",
    )
    r.add_argument(
        "--quiet", action="store_true", help="no progress output (errors and the failure summary still go to stderr)"
    )
    r.add_argument(
        "--dask",
        default=None,
        metavar="ADDRESS",
        help="run on Dask distributed: a scheduler address, or local:N for a local cluster of N workers",
    )
    r.add_argument("--throttle", type=float, default=0.0, help="pause after each item, seconds (demos of interruption)")
    r.add_argument(
        "--item-timeout",
        type=float,
        default=600.0,
        metavar="SECONDS",
        help="time limit for loading each mesh; a mesh over it fails and the batch goes on (default 600; 0: none)",
    )


def _parse_intrinsics(text: str):
    v = _parse_floats(text)
    if len(v) != 4:
        raise argparse.ArgumentTypeError(f"expected four comma-separated numbers FX,FY,CX,CY (pixels), got {text!r}")
    return v


def _add_projection_args(p: argparse.ArgumentParser) -> None:
    """--fov, --intrinsics (+ --convention) and --ortho: one projection at most
    (argparse refuses two with exit status 2: test_cameras.py::test_cli_bad_projections_exit_2)."""
    g = p.add_argument_group("projection", "one of --fov, --intrinsics or --ortho (docs/cameras.md)")
    one = g.add_mutually_exclusive_group()
    one.add_argument(
        "--fov", type=float, default=None, help="vertical field of view, degrees (default 50, or 60 for an orbit)"
    )
    one.add_argument(
        "--intrinsics",
        type=_parse_intrinsics,
        default=None,
        metavar="FX,FY,CX,CY",
        help="pinhole intrinsics in pixels of the --width x --height image (fx != fy and an off-centre "
        "principal point allowed); see --convention",
    )
    one.add_argument(
        "--ortho",
        type=float,
        default=None,
        metavar="HALF_HEIGHT",
        help="orthographic camera seeing HALF_HEIGHT world units above and below the view axis "
        "(the half width follows the image's aspect)",
    )
    g.add_argument(
        "--convention",
        default=None,
        type=str.lower,
        choices=("opencv", "opengl"),
        help="how --intrinsics are given: opencv (default; pixel centres at integers, +v down, centred: "
        "cx = (W-1)/2) or opengl (window coordinates from the bottom-left, centred: cx = W/2)",
    )


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hbao-wgpu", description="Horizon-based ambient occlusion on the GPU (wgpu).")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("render", help="render AO of a mesh, a scene file (.toml) or the built-in demo scene to PNG")
    p.add_argument(
        "mesh",
        nargs="?",
        default=None,
        help="mesh file (OBJ, PLY, STL, GLB...) or scene file (.toml, one PNG per camera); none: the demo scene",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output PNG path (default ao.png; for a scene file: the file's output, {camera} = camera name)",
    )
    p.add_argument("--npy", default=None, help="also write the AO as float32 .npy here")
    p.add_argument("--npy-gbuffer", default=None, help="also write the G-buffer (H, W, 4) .npy here")
    p.add_argument("--bits", type=int, choices=(8, 16), default=8, help="PNG bit depth")
    p.add_argument(
        "--shade",
        action="store_true",
        help="the PNG shows AO x a simple light (Lambert from the upper left, a little ambient) "
        "instead of AO alone, to see the shape; --npy still holds the AO",
    )
    p.add_argument("--width", type=int, default=None, help="image width, pixels (default 512)")
    p.add_argument("--height", type=int, default=None, help="image height, pixels (default 512)")
    _add_projection_args(p)
    p.add_argument(
        "--eye", type=_parse_vec, default=None, help="camera position x,y,z (default: the demo's camera, or an orbit)"
    )
    p.add_argument("--target", type=_parse_vec, default=None, help="camera target x,y,z (default: the mesh's centre)")
    p.add_argument(
        "--near",
        type=float,
        default=None,
        help="near clip distance (default 0.1 for the demo, 1%% of the orbit distance)",
    )
    p.add_argument(
        "--far", type=float, default=None, help="far clip distance (default 20 for the demo, 4x the orbit distance)"
    )
    p.add_argument("--azimuth", type=float, default=35.0, help="orbit azimuth, degrees")
    p.add_argument("--elevation", type=float, default=25.0, help="orbit elevation, degrees")
    p.add_argument(
        "--preset",
        default=None,
        type=str.lower,
        choices=("low", "medium", "high", "ultra", "custom"),
        help="quality preset (README: Accuracy and cost); settings flags given as well override it",
    )
    _add_settings_args(p)
    p.set_defaults(func=_render)
    _add_batch_parser(sub)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as e:  # bad input, or an output that cannot be written
        print(f"hbao-wgpu: error: {e}", file=sys.stderr)
        return 2
    except MemoryError as e:  # the host's or the GPU's (wgpu.GPUOutOfMemoryError): one line, no traceback
        print(f"hbao-wgpu: error: {_out_of_memory(e)}", file=sys.stderr)
        return 3
    except Exception as e:
        if not _gpu_allocation_failed(e):
            raise
        print(f"hbao-wgpu: error: {_out_of_memory(e)}", file=sys.stderr)
        return 3


def _gpu_allocation_failed(e: Exception) -> bool:
    """wgpu-native reports a texture or buffer it cannot allocate as a GPUValidationError
    "Not enough memory left", not a GPUOutOfMemoryError (--width 16384 --height 16384
    under a 4 GiB address space printed its traceback:
    tests/cpu/test_reliability_26.py::test_cli_gpu_allocation_failure_is_one_line)."""
    return type(e).__name__ == "GPUValidationError" and "not enough memory left" in str(e).lower()


def _out_of_memory(e: Exception) -> str:
    """The one-line message of a MemoryError or a failed GPU allocation
    (tests/cpu/test_reliability_26.py::test_cli_out_of_memory_is_one_line)."""
    gpu = type(e).__name__ == "GPUOutOfMemoryError" or _gpu_allocation_failed(e)
    where = "GPU memory" if gpu else "memory"
    detail = " ({})".format("; ".join(ln.strip() for ln in str(e).splitlines() if ln.strip())) if str(e) else ""
    return (
        f"out of {where}{detail}: use a smaller --width / --height, a coarser mesh or fewer meshes, "
        "or a machine with more memory"
    )


if __name__ == "__main__":
    sys.exit(main())
