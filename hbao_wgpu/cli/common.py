"""What the `render` and `batch` commands share: the settings flags (one per
`Settings` field, from `settings.fields_for_cli`), the settings they give, and the
notice that the shaders are compiling."""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time

from ..framing import SCENE_RADIUS_FRACTION, radius_defaults
from ..settings import Settings, fields_for_cli


def parse_floats(text: str):
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def add_settings_args(p: argparse.ArgumentParser) -> None:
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


def settings_flags(args) -> dict:
    """The settings given as command-line flags (not the ones left at None)."""
    return {name: getattr(args, name) for name, _, _ in fields_for_cli() if getattr(args, name) is not None}


def settings_from_args(args, relative: bool = True) -> Settings:
    """The settings of the flags (over --preset, if given).  relative: no --radius means
    a 'scene' radius (framing.radius_defaults; docs/scenefile.md, "Radius"); the demo
    passes False so that its picture stays the one it always was (0.5 view units)
    unless --radius-unit is given."""
    kw = settings_flags(args)
    if relative or "radius_unit" in kw:
        kw = radius_defaults(kw)
    preset = getattr(args, "preset", None)  # --preset (render): the flags given override it
    return Settings.preset(preset, **kw) if preset else Settings(**kw)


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
