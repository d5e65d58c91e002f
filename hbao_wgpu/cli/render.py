"""`hbao-wgpu render [MESH]`: AO of a mesh or the built-in demo scene to a PNG, with
its camera (an orbit around the framed box, or the demo's) and the flags that
change it.  A scene file (.toml) goes to `render_scene`."""

from __future__ import annotations

import argparse
import time
from typing import TYPE_CHECKING

from ..files import check_extension, check_outputs, naming, write_npy, write_png
from ..framing import bounding_radius, frame_bounds, resolve_radius
from .common import add_settings_args, compile_notice, parse_floats, settings_from_args
from .render_scene import render_scene_file

if TYPE_CHECKING:
    from ..gpu import AOResult


def _parse_vec(text: str):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    return tuple(v)


def _render(args) -> int:
    from ..gpu import default_renderer

    if args.mesh is not None and str(args.mesh).lower().endswith(".toml"):
        return render_scene_file(args)
    args.out = args.out or "ao.png"
    args.width, args.height = (_image_side(f"--{n}", getattr(args, n)) for n in ("width", "height"))
    _check_render_outputs(args)
    settings = settings_from_args(args, relative=args.mesh is not None)
    from .. import demo_scene
    from ..scene import to_soup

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
    from ..camera import MAX_SIDE
    from ..checks import integer

    return 512 if v is None else integer(flag, v, 1, MAX_SIDE)


def _render_camera(args, box):
    """(camera, what it shows): the demo's camera or the orbit around the framed box,
    with every camera flag given overriding it; --fov, --intrinsics or --ortho replace
    its projection, which is kept otherwise
    (tests/integration/test_cameras.py::test_cli_projections_match_the_library)."""
    from .. import demo_camera
    from ..camera_input import make_camera, projection_of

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
        from ..camera import ORTHO_RANGE
        from ..checks import number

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
        from ..shade import shade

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
    from ..camera import Camera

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


def _parse_intrinsics(text: str):
    v = parse_floats(text)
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


def add_render_parser(sub) -> None:
    """The `render` command's arguments, in the order `render --help` lists them."""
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
    add_settings_args(p)
    p.set_defaults(func=_render)
