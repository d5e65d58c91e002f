"""Two versions of the package, timed interleaved on the two-layer path: the peel pass,
the downsample and the whole frame, with one and two layers, against a base commit.

    python benchmarks/layer2_ab.py --base ef47d73                 # working tree against ef47d73
    python benchmarks/layer2_ab.py --base HEAD~2 --rounds 4 --runs 5 --size 512
    python benchmarks/layer2_ab.py --base HEAD --quick            # 64 px, 1 round, 1 run

The base is the package and shaders at `--base` (`git archive` into a temporary folder),
the new side the working tree.  Each side runs in a child process of its own (the
Python code differs, not only the shaders), rounds alternating base, new, base, new,
..., so load from other processes hits both alike (the order flips every round); a child renders the accuracy
benchmark's 4 scenes (hbao_wgpu/validation/scenes.py) with the 'high' preset's
sampling at half and quarter resolution, 1 and 2 layers, --runs times each after a
warm-up, and reports AOResult.times_ms.  Reported per scene and setting: medians over
all rounds of the peel pass ('gbuffer_peel'), the downsample and the frame's GPU time
(the sum of the pass times), and per resolution the 2-layer / 1-layer frame ratio over
the 4 scenes (sum of the scenes' medians).  The warm-up renders' AO of both sides is
compared too (max and mean |new - base| of ao and raw_ao).  Writes JSON to --out
(default: a temporary file).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SCENES = ("demo", "sphere_on_floor", "corner", "city")
CONFIGS = [(res, layers) for res in ("half", "quarter") for layers in (2, 1)]


def child(size: int, runs: int, npz: str) -> None:
    """Render every scene and setting `runs` times after a warm-up (whose AO goes to `npz`);
    print {key: [times_ms, ...]} as JSON."""
    import hbao_wgpu as hb
    from hbao_wgpu.validation.scenes import accuracy_scenes

    r = hb.Renderer()
    scenes = accuracy_scenes(size)
    times: dict = {}
    saved = {}
    for k in range(runs + 1):
        for name, (mesh, cam, radius) in scenes.items():
            for res, layers in CONFIGS:
                s = hb.Settings.preset("high", radius=radius, layers=layers, resolution=res)
                a = r.render(mesh, cam, s, intermediates=k == 0)
                key = f"{name} {res} {layers}"
                if k == 0:
                    saved[f"{key} ao"], saved[f"{key} raw_ao"] = a.ao, a.raw_ao
                else:
                    times.setdefault(key, []).append(a.times_ms)
    np.savez(npz, **saved)
    print(json.dumps(times))


def _side(tree: Path, size: int, runs: int, npz: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "XDG_RUNTIME_DIR": os.environ.get("XDG_RUNTIME_DIR", "/tmp")}
    cmd = [sys.executable, str(REPO / "benchmarks" / "layer2_ab.py"), "--child", str(size), str(runs), npz]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, cwd=tree).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--child"]:  # one side's renders, in its own process (_side)
        return child(int(argv[1]), int(argv[2]), argv[3])
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="the commit to time against")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--rounds", type=int, default=3, help="child processes per side, alternating")
    ap.add_argument("--runs", type=int, default=3, help="timed renders per scene and setting in each child")
    ap.add_argument("--quick", action="store_true", help="64 px, 1 round, 1 run")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    size, rounds, runs = (64, 1, 1) if args.quick else (args.size, args.rounds, args.runs)
    load_start, started = list(os.getloadavg()), time.strftime("%Y-%m-%d %H:%M:%S %z")
    sys.path.insert(0, str(REPO / "benchmarks"))
    from _bench import write_json

    tmp = Path(tempfile.mkdtemp(prefix="layer2-ab-"))
    base = tmp / "base"
    base.mkdir()
    archive = subprocess.run(["git", "archive", args.base], cwd=REPO, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
    trees = {"base": base, "new": REPO}
    times: dict = {"base": {}, "new": {}}
    for i in range(rounds):
        order = ("base", "new") if i % 2 == 0 else ("new", "base")  # neither side always runs first
        for side in order:
            for key, ts in _side(trees[side], size, runs, str(tmp / f"{side}.npz")).items():
                times[side].setdefault(key, []).extend(ts)
            print(f"round {i + 1}/{rounds} {side} done", file=sys.stderr)
    med = lambda ts, pick: float(np.median([sum(v for k, v in t.items() if pick(k)) for t in ts]))
    rows = {}
    for key in times["base"]:
        rows[key] = {
            side: {
                "peel_ms": med(times[side][key], lambda k: k == "gbuffer_peel"),
                "downsample_ms": med(times[side][key], lambda k: k == "downsample"),
                "gpu_ms": med(times[side][key], lambda k: True),
                "gpu_ms_all": [sum(t.values()) for t in times[side][key]],
                "n": len(times[side][key]),
            }
            for side in trees
        }
    ratios = {
        res: {
            side: sum(rows[f"{s} {res} 2"][side]["gpu_ms"] for s in SCENES)
            / sum(rows[f"{s} {res} 1"][side]["gpu_ms"] for s in SCENES)
            for side in trees
        }
        for res in ("half", "quarter")
    }
    a, b = np.load(tmp / "base.npz"), np.load(tmp / "new.npz")
    diffs = {k: {"max": float(np.abs(a[k] - b[k]).max()), "mean": float(np.abs(a[k] - b[k]).mean())} for k in a.files}
    for key, row in rows.items():
        o, n = row["base"], row["new"]
        print(
            f"{key:26s} peel {o['peel_ms']:7.2f} -> {n['peel_ms']:7.2f} ms  downsample {o['downsample_ms']:5.2f} -> "
            f"{n['downsample_ms']:5.2f}  frame {o['gpu_ms']:7.1f} -> {n['gpu_ms']:7.1f} ms"
        )
    for res, r in ratios.items():
        print(f"{res}: 2-layer / 1-layer frame over the 4 scenes: base {r['base']:.3f}x, new {r['new']:.3f}x")
    for k, d in diffs.items():
        print(f"|new - base| {k:32s} max {d['max']:.4f} mean {d['mean']:.2e}")
    doc = {
        "command": " ".join(["python", "benchmarks/layer2_ab.py", *argv]),
        "base": args.base,
        "git_head": subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout,
        "cpu_count": os.cpu_count(),
        "load_average_start": load_start,
        "date": started,
        "size": size,
        "rounds": rounds,  # git_head: the new side's commit (the working tree may hold more)
        "runs": runs,
        "rows": rows,
        "frame_ratio_2_over_1": ratios,
        "ao_difference": diffs,
    }
    write_json(Path(args.out) if args.out else tmp / "layer2_ab.json", doc)


if __name__ == "__main__":
    main()
