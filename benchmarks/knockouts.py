"""Where the HBAO pass's time over its loads goes: each part of the one-layer march
taken out of a copy of the shader, timed against the real one.

    python benchmarks/knockouts.py                 # medium and the defaults, 512x512, ~2 min on lavapipe
    python benchmarks/knockouts.py --only medium --runs 61

A knock-out replaces one piece of wgsl/hbao*.wgsl (march_hbao, sample_at or
tangent_sines) with something of no cost that keeps the rest of the code alive; its
AO is wrong and only its time counts.  Each is compiled into a Renderer of its own
from a temporary copy of wgsl/, and timed against a Renderer of the real shaders
the way benchmarks/shader_ab.py times two versions (interleaved, the HBAO pass alone
after an empty marker pass, blur off, one layer): the ratio knocked-out / real is
what the pass would cost without that piece.  'everything' leaves only the loads
and a sum, which should land near 1 / (benchmarks/gather_ceiling.py's ratio): the
check that the method measures what the ceiling does.  A substitution whose text is
no longer in the shader stops the run (the shader changed; update the table below).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

import _bench  # benchmarks/_bench.py: benchmarks/ is on sys.path when this runs as a script

# first, before hbao_wgpu: shader_ab puts the checkout's package on sys.path (Ceiling: gather_ceiling's)
from shader_ab import Ceiling, compare_hbao, renderer_from_shaders, timed_settings

import hbao_wgpu as hb
from hbao_wgpu.gpu import request_device

REPO = Path(__file__).resolve().parent.parent

# the e of march_hbao with the snap correction (the face plane's sine along the sample's ray)
_E = """    let len_d = sqrt(st.dist2);
    var e = st.d.z / len_d;
    if SNAP {
        let t = plane_dir(px, st.ray);
        let len_t = sqrt(dot3(t));
        e = fma(st.d.z, len_t, -t.z * len_d) / (len_d * len_t);
    }"""
# hbao_sample's result: (h, ao) after the sample
_UPDATE = """    return vec2<f32>(select(h, e, rise), select(ao, fma(w, e - h, ao), rise));"""
_POINT = """    st.d = point_on(st.ray, tx.z) - px.pos;
    st.dist2 = dot3(st.d);"""

_NO_TANGENT = (
    "    let sines = tangent_sines(px, dir_px);\n    var h",
    "    let sines = vec2<f32>(0.5, 0.25);\n    var h",
)

# name -> (what is taken out, [(text in wgsl/hbao*.wgsl, its replacement), ...])
KNOCKOUTS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "snap_correction": (
        "the face plane's sine along the snapped sample's ray (plane_dir, |t|, the combined division)",
        [(_E, "    let len_d = sqrt(st.dist2);\n    var e = st.d.z / len_d;")],
    ),
    "divider": (
        "the two square roots and the division of e (the CPU's divider unit), as multiplications",
        [
            (
                _E,
                _E.replace("sqrt(st.dist2)", "st.dist2")
                .replace("sqrt(dot3(t))", "dot3(t)")
                .replace("st.d.z / len_d", "st.d.z * len_d")
                .replace(") / (len_d * len_t)", ") * (len_d * len_t)"),
            )
        ],
    ),
    "sample_point": (
        "the sample's point and offset (texel_ray, point_on, d, |d|^2)",
        [(_POINT, "    st.d = vec3<f32>(st.ray.xy, tx.z);\n    st.dist2 = tx.z;")],
    ),
    "validity": (
        "the tests that a sample counts (background, centre texel, beyond R)",
        [("let used = st.use_it && st.dist2 > 0.0 && x < 1.0;", "let used = true;")],
    ),
    "update": (
        "the horizon's and the sum's selects (every sample raises the horizon)",
        [(_UPDATE, "    return vec2<f32>(e, fma(w, e - h, ao));")],
    ),
    "tangent": ("the tangent's sines per direction (tangent_sines)", [_NO_TANGENT]),
    "everything": (
        "all of the march's arithmetic: the loads and a sum are left",
        [
            (_POINT, "    st.d = vec3<f32>(0.0, 0.0, tx.z);\n    st.dist2 = tx.z;"),
            (
                _E + "\n",
                "    var e = st.dist2;\n",
            ),
            ("let used = st.use_it && st.dist2 > 0.0 && x < 1.0;", "let used = true;"),
            (_UPDATE, "    return vec2<f32>(h, ao + e);"),
            (
                "    let sines = tangent_sines(px, dir_px);\n    var h",
                "    let sines = vec2<f32>(0.5, 0.25);\n    var h",
            ),
        ],
    ),
}


def knocked_out(folder: Path, name: str) -> Path:
    """A copy of `folder` (the shaders) with knock-out `name` applied to the HBAO pass's
    files (hbao*.wgsl), each piece where it occurs."""
    out = Path(tempfile.mkdtemp(prefix=f"wgsl-{name}-"))
    for path in folder.glob("*.wgsl"):
        shutil.copy(path, out / path.name)
    texts = {p.name: p.read_text() for p in sorted(out.glob("hbao*.wgsl"))}
    for old, new in KNOCKOUTS[name][1]:
        where = [f for f, t in texts.items() if old in t]
        count = sum(t.count(old) for t in texts.values())
        if count != 1:
            raise SystemExit(
                f"knock-out {name!r}: its text occurs {count} times in wgsl/hbao*.wgsl, "
                f"not once (the shader changed; update KNOCKOUTS):\n{old}"
            )
        texts[where[0]] = texts[where[0]].replace(old, new)
    for f, t in texts.items():
        (out / f).write_text(t)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--runs", type=int, default=41)
    ap.add_argument("--only", default="medium,defaults", help="settings: defaults and/or presets, comma-separated")
    ap.add_argument("--knockouts", default=",".join(KNOCKOUTS), help="comma-separated names (default: all)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 64x64, 2 rounds, output to a temporary folder")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/knockouts.json)")
    args = ap.parse_args(argv)
    if args.quick:
        args.size, args.runs = "64x64", 2
    names = args.knockouts.split(",")
    if unknown := set(names) - set(KNOCKOUTS):
        ap.error(f"--knockouts: unknown {sorted(unknown)}; choose from {sorted(KNOCKOUTS)}")
    try:
        settings = timed_settings(args.only)
    except ValueError as e:
        ap.error(f"--only: {e}")
    out = _bench.out_path(args.out, args.quick, "knockouts.json")
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    w, h = (int(v) for v in args.size.lower().split("x"))
    device = request_device()
    mesh, cam = hb.demo_scene(), hb.demo_camera(w, h)
    real = renderer_from_shaders(device, REPO / "wgsl", settings.values(), mesh, cam)
    doc = _bench.run_record("knockouts.py", argv, real)
    gm = real.upload(mesh)
    rows = []
    for name in names:
        folder = knocked_out(REPO / "wgsl", name)
        try:
            ko = renderer_from_shaders(device, folder, settings.values(), mesh, cam)
        finally:
            shutil.rmtree(folder)
        versions = {"base": (real, Ceiling(real)), "new": (ko, Ceiling(ko))}
        for sname, s in settings.items():
            row = compare_hbao(versions, gm, cam, s, args.runs)
            rows.append({"knockout": name, "what": KNOCKOUTS[name][0], "setting": sname, "size": f"{w}x{h}", **row})
            print(
                f"{name:16s} {sname:9s} real {row['base_gpu_median_ms']:8.2f} ms  "
                f"without {row['new_gpu_median_ms']:8.2f} ms  "
                f"ratio {row['ratio_gpu']:.3f} (process CPU time {row['ratio_cpu']:.3f})",
                flush=True,
            )
    doc.update(
        ratio="knocked-out / real HBAO pass time: median of the per-run ratios (GPU timestamps; ratio_cpu: process "
        "CPU time), both timed alone after an empty marker pass, interleaved in the same run",
        results=rows,
    )
    _bench.write_json(out, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
