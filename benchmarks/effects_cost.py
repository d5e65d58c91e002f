"""Per-effect GPU cost: the HBAO or blur pass time with each effect on and off.

    XDG_RUNTIME_DIR=/tmp python benchmarks/effects_cost.py [--size 1024] [--runs 7]

Demo scene at size x size, default Settings otherwise.  Each pair (on, off) is timed
with timestamp queries, alternating on/off runs after 2 warm-up runs each, and the
medians are reported.  Writes benchmarks/results/effects_cost.json and .md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

import hbao_wgpu as hb  # noqa: E402
import hbao_wgpu.gpu as gpu  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
BASE = hb.Settings(blur="none")

# (effect, pass measured, settings with it on, settings with it off, note)
PAIRS = [
    ("rotate", "hbao", BASE, BASE.replace(rotate=False), "per-pixel rotation of the direction set"),
    ("jitter", "hbao", BASE, BASE.replace(jitter=False), "per-pixel offset of the first step"),
    ("snap", "hbao", BASE, BASE.replace(snap=False), "snap samples to texel centres"),
    ("attenuation", "hbao", BASE, BASE.replace(attenuation=False), "W(r) = 1 - r^2/R^2"),
    ("noise (blue vs none)", "hbao", BASE, BASE.replace(noise="none"), "none also compiles out rotation and jitter"),
    (
        "rotate+jitter code only",
        "hbao",
        "forced",
        BASE.replace(noise="none"),
        "'none' noise with ROTATE/JITTER forced on: same samples, same image, only the code differs",
    ),
    ("estimator gtao (vs hbao)", "hbao", BASE.replace(estimator="gtao"), BASE, "a choice, not on/off"),
    ("blur gaussian k=2", "blur", hb.Settings(blur="gaussian", blur_passes=2), BASE, "4 dispatches of 5 taps"),
    (
        "blur gaussian_wide k=2",
        "blur",
        hb.Settings(blur="gaussian_wide", blur_passes=2),
        BASE,
        "2 dispatches of 11 taps",
    ),
    (
        "blur bilateral k=2",
        "blur",
        hb.Settings(blur="bilateral", blur_passes=2),
        BASE,
        "2 dispatches of 11 taps with depth weights",
    ),
]
FEWEST = hb.Settings(rotate=False, jitter=False, snap=False, attenuation=False, noise="none", blur="none")
ALL = hb.Settings(rotate=True, jitter=True, snap=True, attenuation=True, noise="blue", blur="bilateral", blur_passes=2)


PASSES = ("gbuffer", "linearize_depth", "hbao", "blur")


def render_times(r, mesh, cam, s):
    """GPU ms per pass; a pass that did not run counts 0."""
    if s == "forced":
        with r.force_constants("hbao", ROTATE=1, JITTER=1):
            t = r.render(mesh, cam, BASE.replace(noise="none")).times_ms
    else:
        t = r.render(mesh, cam, s).times_ms
    return {k: t.get(k, 0.0) for k in PASSES}


def pair(r, mesh, cam, a, b, runs):
    ta, tb = [], []
    for _ in range(2):
        render_times(r, mesh, cam, a), render_times(r, mesh, cam, b)
    for _ in range(runs):
        ta.append(render_times(r, mesh, cam, a))
        tb.append(render_times(r, mesh, cam, b))
    med = lambda ts: {k: float(np.median([t[k] for t in ts])) for k in ts[0]}
    low = lambda ts: {k + "_min": float(np.min([t[k] for t in ts])) for k in ts[0]}
    return {**med(ta), **low(ta)}, {**med(tb), **low(tb)}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args(argv)
    r = gpu.Renderer()
    if not r.has_timestamps:
        sys.exit("this adapter has no timestamp queries")
    mesh, cam = hb.demo_scene(), hb.demo_camera(args.size, args.size)
    rows = []
    for name, pas, on, off, note in PAIRS:
        t_on, t_off = pair(r, mesh, cam, on, off, args.runs)
        rows.append(
            dict(
                effect=name,
                pass_=pas,
                on_ms=t_on[pas],
                off_ms=t_off[pas],
                on_min_ms=t_on[pas + "_min"],
                off_min_ms=t_off[pas + "_min"],
                note=note,
            )
        )
        print(f"{name:28s} {pas:5s} on {t_on[pas]:8.2f} ms  off {t_off[pas]:8.2f} ms", flush=True)
    t_all, t_few = pair(r, mesh, cam, ALL, FEWEST, args.runs)
    tot = lambda t: sum(t[k] for k in PASSES)
    totals = {"all_effects": dict(t_all, total=tot(t_all)), "fewest_effects": dict(t_few, total=tot(t_few))}
    print("totals", totals)
    info = r.adapter_info
    out = dict(
        size=args.size,
        runs=args.runs,
        scene="demo_scene / demo_camera",
        adapter=f"{info.get('device')} ({info.get('description')})",
        machine=platform.processor() or platform.machine(),
        cpus=os.cpu_count(),
        date=time.strftime("%Y-%m-%d"),
        rows=rows,
        totals=totals,
        all_effects_settings=repr(ALL),
        fewest_effects_settings=repr(FEWEST),
    )
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "effects_cost.json"), "w") as f:
        json.dump(out, f, indent=2)
    md = [
        f"# Effect cost on {out['adapter']}, {os.cpu_count()} CPU cores",
        "",
        f"Demo scene at {args.size}x{args.size}; GPU pass time from timestamp queries, median of "
        f"{args.runs} alternating runs after warm-up (min in brackets: lavapipe runs on the CPU, so "
        f"other load on the machine inflates single runs). Reproduce: `XDG_RUNTIME_DIR=/tmp python "
        f"benchmarks/effects_cost.py --size {args.size}`.",
        "",
        "| effect | pass | on, median [min] (ms) | off, median [min] (ms) | off / on (medians) | note |",
        "| --- | --- | ---: | ---: | ---: | --- |",
    ]
    for row in rows:
        md.append(
            f"| {row['effect']} | {row['pass_']} | {row['on_ms']:.1f} [{row['on_min_ms']:.1f}] | "
            f"{row['off_ms']:.1f} [{row['off_min_ms']:.1f}] | {row['off_ms'] / row['on_ms']:.2f} | {row['note']} |"
        )
    md += [
        "",
        "| settings | gbuffer (ms) | hbao (ms) | blur (ms) | total (ms) |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for k, label in (
        ("fewest_effects", "fewest effects: rotate/jitter/snap/attenuation off, noise none, blur none"),
        ("all_effects", "all effects: all on, blue noise, bilateral blur k=2"),
    ):
        t = totals[k]
        md.append(f"| {label} | {t['gbuffer']:.1f} | {t['hbao']:.1f} | {t['blur']:.1f} | {t['total']:.1f} |")
    with open(os.path.join(HERE, "results", "effects_cost.md"), "w") as f:
        f.write("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
