"""The two-layer path before and after the peel moved to the AO resolution, timed
interleaved: the peel pass, the downsample and the whole frame, with one and two layers.

    python benchmarks/layer2_ab.py                      # in one process (the legacy peel emulated)
    python benchmarks/layer2_ab.py --rounds 4 --runs 3 --size 512
    python benchmarks/layer2_ab.py --base ef47d73       # against a commit, one process per side
    python benchmarks/layer2_ab.py --quick              # 64 px, 1 round, 1 run

Without --base both sides share one process and device, render by render (A, B, B, A,
...): the new side is this checkout's Renderer, the base a second Renderer whose peel
is the legacy one (legacy_renderer: the full-resolution peel and the layer-2 downsample
dispatch, timed together under the peel's slot), whose AO is the base commit's bit for
bit.  Cross-process timings on a loaded lavapipe machine varied 3x for the same code
between processes (97-358 ms for one frame), so this is the mode to trust for frame
times.  With --base the base is the package and shaders at that commit (`git archive`
into a temporary folder), each side a child process of its own, rounds alternating (the
side that runs first flips every round).  Either way the accuracy benchmark's 4 scenes
(hbao_wgpu/validation/scenes.py) are rendered with the 'high' preset's sampling at half
and quarter resolution, 1 and 2 layers.  Reported per scene and setting: medians of the
peel pass ('gbuffer_peel'), the downsample and the frame's GPU time (the sum of the pass
times), per resolution the 2-layer / 1-layer frame ratio over the 4 scenes (sum of the
scenes' medians), and max and mean |AO new - base| of the warm-up renders.  Writes JSON
to --out (default: a temporary file).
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


def legacy_renderer(device):
    """A Renderer (on `device`) whose peel is the one before it ran at the AO resolution:
    the full-resolution peel (layer 1's full-resolution view z, depth buffer and camera)
    followed by the layer-2 downsample dispatch, both under the peel's timestamp slot
    (begin of the render pass, end of the dispatch).  Its AO must be the base commit's bit
    for bit (the --base mode checks the same thing across processes)."""
    from hbao_wgpu.gpu import Renderer
    from hbao_wgpu.gpu.passes import DownsamplePass, GBufferPass, PeelPass
    from hbao_wgpu.params import layer_separation

    r = Renderer(device)
    ds = next(p for p in r.ao_passes if isinstance(p, DownsamplePass))

    class LegacyPeelPass(PeelPass):
        def targets(self, t):
            return t.layer2.gbuffer, t.layer2.view_z, t.depth

        at_ao_resolution = False  # the full-resolution peel

        def bind_group(self, frame):
            t = frame.targets
            sep = np.array([layer_separation(frame.settings), 0, 0, 0], np.float32)
            self.device.queue.write_buffer(self.peel_buffer, 0, sep)
            views = ({"buffer": self.camera_buffer}, t.view(t.view_z), {"buffer": self.peel_buffer})
            entries = [{"binding": i, "resource": v} for i, v in enumerate(views)]
            make = lambda: self.device.create_bind_group(layout=self.layouts[0], entries=entries, label="legacy peel")
            return t.bind_groups.get("legacy peel", make)

        def encode(self, enc, frame, pipes, res, ts):
            begin = end = None
            if ts is not None:
                begin = {
                    "query_set": ts["query_set"],
                    "beginning_of_pass_write_index": ts["beginning_of_pass_write_index"],
                }
                end = {"query_set": ts["query_set"], "end_of_pass_write_index": ts["end_of_pass_write_index"]}
            GBufferPass.encode(self, enc, frame, pipes, res, begin)
            t = frame.targets
            entries = [
                {"binding": 0, "resource": t.view(t.layer2.view_z)},
                {"binding": 1, "resource": t.view(t.layer2.view_z_low)},
            ]
            group = t.bind_groups.get("legacy downsample_2", lambda: ds.own_group(entries, "downsample_2"))
            pipe = pipes.get(ds, ds.constants(frame.settings))
            ds._dispatch(enc, frame, end, [("downsample_2", pipe, group)], group0=frame.params_group)

    i = next(i for i, p in enumerate(r.ao_passes) if isinstance(p, PeelPass))
    r.ao_passes[i] = LegacyPeelPass(device, r._shared_layouts)
    return r


def in_process(size: int, rounds: int) -> dict:
    """Both peels on one device in one process, render by render: {side: {key: [times_ms]}}
    and the AO of each side's first render per key."""
    import hbao_wgpu as hb
    from hbao_wgpu.gpu import Renderer
    from hbao_wgpu.validation.scenes import accuracy_scenes

    new = Renderer()
    renderers = {"new": new, "base": legacy_renderer(new.device)}
    scenes = {k: (new.upload(m), c, rad) for k, (m, c, rad) in accuracy_scenes(size).items()}
    times: dict = {"base": {}, "new": {}}
    ao: dict = {"base": {}, "new": {}}
    for i in range(rounds + 1):  # round 0: warm-up (pipelines), its AO kept
        for name, (mesh, cam, radius) in scenes.items():
            for res, layers in CONFIGS:
                s = hb.Settings.preset("high", radius=radius, layers=layers, resolution=res)
                key = f"{name} {res} {layers}"
                for side in ("base", "new") if i % 2 == 0 else ("new", "base"):
                    a = renderers[side].render(mesh, cam, s)
                    if i == 0:
                        ao[side][key] = a.ao
                    else:
                        times[side].setdefault(key, []).append(a.times_ms)
    return {"times": times, "ao": ao}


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
    ap.add_argument("--base", default=None, help="the commit to time against (default: the legacy peel, in process)")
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
    if args.base is None:  # one process: the legacy peel emulated on this checkout's passes
        got = in_process(size, rounds * runs)
        times, aos = got["times"], got["ao"]
        trees = {"base": None, "new": None}
    else:
        base = tmp / "base"
        base.mkdir()
        archive = subprocess.run(["git", "archive", args.base], cwd=REPO, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
        trees = {"base": base, "new": REPO}
        times = {"base": {}, "new": {}}
        for i in range(rounds):
            order = ("base", "new") if i % 2 == 0 else ("new", "base")  # neither side always runs first
            for side in order:
                for key, ts in _side(trees[side], size, runs, str(tmp / f"{side}.npz")).items():
                    times[side].setdefault(key, []).extend(ts)
                print(f"round {i + 1}/{rounds} {side} done", file=sys.stderr)
        a, b = np.load(tmp / "base.npz"), np.load(tmp / "new.npz")
        aos = {"base": {k: a[k] for k in a.files}, "new": {k: b[k] for k in b.files}}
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
    a, b = aos["base"], aos["new"]
    diffs = {k: {"max": float(np.abs(a[k] - b[k]).max()), "mean": float(np.abs(a[k] - b[k]).mean())} for k in a}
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
