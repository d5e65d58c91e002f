"""`hbao-wgpu batch`: AO for many meshes x views (hbao_wgpu.batch; docs/batch.md),
its arguments and the call of `run_batch`."""

from __future__ import annotations

import argparse
import sys

from .common import add_settings_args, parse_floats, settings_from_args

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

    from ..batch import OrbitViews, run_batch
    from ..batch.report import report_interrupted, report_summary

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


def add_batch_parser(sub) -> None:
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
    add_settings_args(p)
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
        type=parse_floats,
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
