"""`hbao-wgpu render scene.toml`: one PNG per camera of a scene file
(docs/scenefile.md); the file decides resolution, cameras and outputs."""

from __future__ import annotations

import os

from .common import compile_notice, settings_flags


def _flag_given(v) -> bool:
    """A flag left at its default is None (or False, a store_true flag); a 0 is given
    (`0 in (None, False)` is true, so --width 0 was ignored with a scene file)."""
    return v is not None and v is not False


def render_scene_file(args) -> int:
    """`hbao-wgpu render scene.toml`: one PNG per camera of the scene file; settings
    flags given on the command line override the file's [settings]; --out (a pattern,
    may hold {camera}) overrides the file's output."""
    from ..gpu import default_renderer
    from ..scenefile import load_scene, output_paths, settings_from_table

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
    cli = settings_flags(args)
    from ..settings import PRESETS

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
    from ..scenefile import render_scene

    for name, png, res in render_scene(scene, r, settings):
        t = res.times_ms
        # times_ms holds only the passes that ran (no 'blur' without a blur)
        gpu = "; GPU ms " + ", ".join(f"{name} {ms:.1f}" for name, ms in t.items()) if t else ""
        print(
            f"wrote {png} (camera {name}, {res.ao.shape[1]}x{res.ao.shape[0]}, "
            f"{res.draws}/{len(scene.meshes)} meshes drawn{gpu}; passes: {', '.join(res.passes)})"
        )
