"""Batch throughput: `hbao-wgpu batch` against a plain Python loop over the library call.

    python benchmarks/batch_throughput.py                    # 256 and 512, 20 and 60 items
    python benchmarks/batch_throughput.py --sizes 256 --items 40 --no-cli
    python benchmarks/batch_throughput.py --kill-resume-demo # 200 items, killed twice, resumed
    python benchmarks/batch_throughput.py --quick            # 5 tiny items, 1 repeat, to a temporary folder

In a source checkout it times the checkout's hbao_wgpu (put first on sys.path, whether
or not a package is installed); elsewhere the installed one.  The CLI subprocesses
import the same hbao_wgpu as this process.

For each (resolution, item count), on the same generated meshes and orbit views:

* loop:   for each mesh, ``to_soup`` once, then for each view
          ``hbao_wgpu.render(soup, camera)`` and ``write_png`` -- the obvious loop a
          user writes over the library call (one process-wide device as well);
* batch:  ``run_batch(...)`` in this process (loader and writer threads, manifest);
* cli:    ``hbao-wgpu batch`` as a subprocess, end to end (process start, device
          creation and shader compilation included).

loop and batch run in the same process on the same, already warm device (pipelines
compiled by a warm-up render at each size), alternating, best of --repeat.
Items/s = items / wall seconds.  Results go to benchmarks/results/batch_throughput.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

if os.path.isfile(os.path.join(ROOT, "hbao_wgpu", "__init__.py")):
    sys.path.insert(0, ROOT)  # in a source checkout: time the code beside this file, installed or not

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.batch import OrbitViews, collect_inputs, resolve_camera, run_batch  # noqa: E402
from hbao_wgpu.files import write_png  # noqa: E402
from hbao_wgpu.validation.scenes import generate_meshes  # noqa: E402

sys.path.insert(0, HERE)
import _bench  # noqa: E402  (benchmarks/_bench.py)

VIEWS_PER_MESH = 5


def _env():
    """The CLI subprocesses' environment: they import the hbao_wgpu this process runs
    (installed or the source checkout), so the two modes time the same code."""
    env = dict(os.environ)
    env.setdefault("XDG_RUNTIME_DIR", "/tmp")
    home = os.path.dirname(os.path.dirname(os.path.abspath(hb.__file__)))
    env["PYTHONPATH"] = home + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def plain_loop(paths, views, size, out_dir, settings):
    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    n = 0
    for mi, p in enumerate(paths):
        soup = hb.to_soup(p)
        for vi, spec in enumerate(views.specs()):
            cam = resolve_camera(spec, soup.bounds, size, size)
            res = hb.render(soup, cam, settings)
            write_png(os.path.join(out_dir, f"m{mi:03d}_v{vi:03d}.png"), res.ao)
            n += 1
    return n, time.perf_counter() - t0


def batch_inproc(paths, views, size, out_dir, settings, renderer):
    t0 = time.perf_counter()
    s = run_batch(paths, views, out_dir, settings, width=size, height=size, renderer=renderer, quiet=True, resume=False)
    assert s["ok"] == s["total"], s
    return s["total"], time.perf_counter() - t0


def batch_cli(mesh_dir, size, out_dir):
    cmd = [
        sys.executable,
        "-m",
        "hbao_wgpu.cli",
        "batch",
        mesh_dir,
        "--out",
        out_dir,
        "--views",
        str(VIEWS_PER_MESH),
        "--width",
        str(size),
        "--height",
        str(size),
        "--quiet",
        "--no-resume",
    ]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=_env(), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {p.stderr}")
    s = json.load(open(os.path.join(out_dir, "summary.json")))
    return s["total"], wall, s["wall_s"]


def throughput(args, work):
    from hbao_wgpu.gpu import default_renderer

    r = default_renderer()
    info = r.adapter_info
    print(
        f"adapter: {info.get('device')} ({info.get('adapter_type')}, {info.get('backend_type')}); "
        f"{os.cpu_count()} CPU cores"
    )
    load0 = os.getloadavg()  # other jobs on the machine make the numbers noisy; recorded
    settings = hb.Settings()
    views = OrbitViews(VIEWS_PER_MESH, elevations=(20.0, 40.0))
    rows = []
    for size in args.sizes:
        # Warm-up: compile pipelines and make the textures of this size for both modes.
        hb.render(hb.demo_scene(), hb.demo_camera(size, size), settings)
        for n_items in args.items:
            n_mesh = max(1, n_items // VIEWS_PER_MESH)
            mdir = os.path.join(work, f"meshes_{n_mesh}")
            if not os.path.isdir(mdir):
                generate_meshes(mdir, n_mesh, seed=7)
            paths = collect_inputs(mdir)
            best = {"loop": None, "batch": None}
            for rep in range(args.repeat):
                for mode in ("loop", "batch") if rep % 2 == 0 else ("batch", "loop"):
                    od = os.path.join(work, f"out_{mode}_{size}_{n_items}")
                    shutil.rmtree(od, ignore_errors=True)
                    if mode == "loop":
                        n, wall = plain_loop(paths, views, size, od, settings)
                    else:
                        n, wall = batch_inproc(paths, views, size, od, settings, r)
                    if best[mode] is None or wall < best[mode][1]:
                        best[mode] = (n, wall)
            row = {
                "size": size,
                "items": best["loop"][0],
                "meshes": len(paths),
                "views_per_mesh": VIEWS_PER_MESH,
                "loop_items_per_s": best["loop"][0] / best["loop"][1],
                "batch_items_per_s": best["batch"][0] / best["batch"][1],
                "loop_wall_s": best["loop"][1],
                "batch_wall_s": best["batch"][1],
            }
            row["batch_over_loop"] = row["batch_items_per_s"] / row["loop_items_per_s"]
            if args.cli:
                od = os.path.join(work, f"out_cli_{size}_{n_items}")
                shutil.rmtree(od, ignore_errors=True)
                n, wall, inner = batch_cli(mdir, size, od)
                row.update(cli_items_per_s_end_to_end=n / wall, cli_wall_s=wall, cli_run_batch_wall_s=inner)
            rows.append(row)
            print(
                f"{size:4d}x{size:<4d} {row['items']:4d} items: loop {row['loop_items_per_s']:6.2f} items/s, "
                f"batch {row['batch_items_per_s']:6.2f} items/s (x{row['batch_over_loop']:.2f})"
                + (
                    f", CLI end to end {row['cli_items_per_s_end_to_end']:6.2f} items/s "
                    f"({row['cli_wall_s']:.1f} s incl. start-up)"
                    if args.cli
                    else ""
                ),
                flush=True,
            )
    return {
        "adapter": {k: info.get(k) for k in ("device", "adapter_type", "backend_type", "description")},
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "settings": "defaults",
        "outputs": "8-bit PNG per item",
        "repeat": args.repeat,
        "load_average_before_after": [load0, os.getloadavg()],
        "rows": rows,
    }


def _count_lines(path):
    try:
        with open(path, "rb") as fh:
            return fh.read().count(b"\n")
    except FileNotFoundError:
        return 0


def kill_resume_demo(work, n_mesh=20, views=10, size=64):
    """>= 200 items from one command; SIGKILL at ~1/3, SIGINT at ~2/3, then run to completion."""
    import imageio.v3 as iio

    mdir = os.path.join(work, "demo_meshes")
    generate_meshes(mdir, n_mesh, seed=3)
    out = os.path.join(work, "demo_out")
    shutil.rmtree(out, ignore_errors=True)
    total = n_mesh * views
    cmd = [
        sys.executable,
        "-m",
        "hbao_wgpu.cli",
        "batch",
        mdir,
        "--out",
        out,
        "--views",
        str(views),
        "--elevations",
        "10,30,50",
        "--width",
        str(size),
        "--height",
        str(size),
        "--npy",
    ]
    print("demo command:", " ".join(cmd))
    log = {"items": total, "size": size, "runs": []}
    manifest = os.path.join(out, "manifest.jsonl")
    for sig, frac in ((signal.SIGKILL, 1 / 3), (signal.SIGINT, 2 / 3)):
        p = subprocess.Popen(
            cmd + ["--throttle", "0.02", "--quiet"],
            env=_env(),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            # a backgrounded parent ignores SIGINT; the child must not inherit that
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        while p.poll() is None and _count_lines(manifest) < int(total * frac):
            time.sleep(0.01)
        if p.poll() is not None:
            raise RuntimeError("the demo run ended before it could be interrupted")
        p.send_signal(sig)
        rc = p.wait()
        lines = _count_lines(manifest)
        leftovers = [f for f in os.listdir(out) if ".tmp" in f]
        log["runs"].append(
            {
                "signal": signal.Signals(sig).name,
                "rc": rc,
                "manifest_lines_after": lines,
                "temporaries_left": len(leftovers),
                "stderr_tail": p.stderr.read().decode()[-300:],
            }
        )
        print(f"  {signal.Signals(sig).name} -> rc {rc}; manifest has {lines} lines; {len(leftovers)} temporaries left")
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=_env(), capture_output=True, text=True)
    s = json.load(open(os.path.join(out, "summary.json")))
    log["runs"].append(
        {
            "signal": None,
            "rc": p.returncode,
            "wall_s": time.perf_counter() - t0,
            "skipped": s["skipped"],
            "rendered": s["rendered"],
            "ok": s["ok"],
            "failed": s["failed"],
            "stdout_tail": p.stdout[-400:],
        }
    )
    print(f"  final run -> rc {p.returncode}; skipped {s['skipped']}, rendered {s['rendered']}, ok {s['ok']}")
    # Verify: one ok record per item, every PNG decodes and equals the quantised .npy.
    recs = [json.loads(line) for line in open(manifest)]
    ids = [r["id"] for r in recs]
    bad = []
    for r in recs:
        try:
            png = iio.imread(os.path.join(out, r["outputs"]["png"]))
            ao = np.load(os.path.join(out, r["outputs"]["npy"]))
            if png.shape != (size, size) or not np.array_equal(png, np.round(np.clip(ao, 0, 1) * 255).astype(np.uint8)):
                bad.append(r["id"])
        except Exception as e:  # noqa: BLE001 - any failure to decode is a finding
            bad.append(f"{r['id']}: {e}")
    files = os.listdir(out)
    check = {
        "manifest_records": len(recs),
        "unique_ids": len(set(ids)),
        "all_ok": all(r["status"] == "ok" for r in recs),
        "png_files": sum(f.endswith(".png") for f in files),
        "npy_files": sum(f.endswith(".npy") for f in files),
        "temporaries_left": sum(".tmp" in f for f in files),
        "bad_outputs": bad,
    }
    check["passed"] = (
        p.returncode == 0
        and len(recs) == total
        and len(set(ids)) == total
        and check["all_ok"]
        and check["png_files"] == total
        and check["npy_files"] == total
        and not check["temporaries_left"]
        and not bad
    )
    log["check"] = check
    print(f"  verified: {check}")
    return log


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=lambda s: [int(x) for x in s.split(",")], default=[256, 512])
    ap.add_argument(
        "--items",
        type=lambda s: [int(x) for x in s.split(",")],
        default=[20, 60],
        help=f"item counts (multiples of {VIEWS_PER_MESH}: meshes x {VIEWS_PER_MESH} views)",
    )
    ap.add_argument("--repeat", type=int, default=2, help="best of this many runs per mode (alternating order)")
    ap.add_argument(
        "--cli",
        default=True,
        action=argparse.BooleanOptionalAction,
        help="also time the hbao-wgpu batch command end to end",
    )
    ap.add_argument("--kill-resume-demo", action="store_true", help="also run the 200-item kill/resume demo")
    ap.add_argument("--no-throughput", action="store_true", help="skip the throughput part")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/batch_throughput.json)")
    ap.add_argument(
        "--quick", action="store_true", help="smoke run: one 32 px size, 5 items, 1 repeat, to a temporary folder"
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.items, args.repeat = [32], [VIEWS_PER_MESH], 1
    args.out = str(_bench.out_path(args.out, args.quick, "batch_throughput.json"))
    return args


def _write_result(result, path):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(result, fh, indent=1)
    os.replace(tmp, path)
    print(f"wrote {path}")


def main(argv=None):
    args = _parse(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    result = {}
    if os.path.exists(args.out):  # the other part's figures stay
        try:
            result = json.load(open(args.out))
        except ValueError:
            result = {}
    with tempfile.TemporaryDirectory(prefix="hbao-batch-bench-") as work:
        if not args.no_throughput:
            result["throughput"] = throughput(args, work)
            result["command"] = "python benchmarks/batch_throughput.py " + " ".join(
                argv if argv is not None else sys.argv[1:]
            )
        if args.kill_resume_demo:
            result["kill_resume_demo"] = kill_resume_demo(work)
    _write_result(result, args.out)
    if "kill_resume_demo" in result and args.kill_resume_demo and not result["kill_resume_demo"]["check"]["passed"]:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
