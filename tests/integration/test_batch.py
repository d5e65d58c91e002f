"""Batch rendering: planning, faults, resume after a kill, Dask parity."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hbao_wgpu import Camera, Settings
from hbao_wgpu.batch import (
    MANIFEST,
    BatchConfig,
    OrbitViews,
    collect_inputs,
    load_camera_list,
    plan,
    read_manifest,
    resolve_camera,
    run_batch,
)
from hbao_wgpu.framing import bounding_radius, frame_bounds
from hbao_wgpu.validation.scenes import generate_meshes

SIZE = 32  # small images keep the whole file well under the 90 s budget on 2 cores


def _cli(*args, cwd, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "hbao_wgpu.cli", "batch", *args],
        cwd=cwd,
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _default_sigint():
    # A runner started in the background (`cmd &`) ignores SIGINT and children inherit
    # that; give the child Python's usual Ctrl-C handling back.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _lines(path):
    with open(path, encoding="utf-8") as fh:
        return [json.loads(line) for line in fh]


def _fault_meshes(folder):
    """A mesh file that does not parse and a mesh with a NaN vertex."""
    with open(os.path.join(folder, "corrupt.ply"), "wb") as fh:
        fh.write(b"ply\nformat garbage 9.9\n\x00\x01\x02\x03")
    with open(os.path.join(folder, "nanvert.obj"), "w") as fh:
        fh.write("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    d = tmp_path_factory.mktemp("meshes")
    return generate_meshes(d, 6, seed=1), str(d)


# ------------------------------------------------------------------ planning (no GPU)
def test_inputs_folder_glob_and_list_file(tmp_path, meshes):
    paths, folder = meshes
    assert collect_inputs(folder) == sorted(paths)
    assert collect_inputs(os.path.join(folder, "scene00[0-2].ply")) == sorted(paths)[:3]
    lst = tmp_path / "list.txt"
    lst.write_text(f"# two meshes\n{paths[4]}\n\n{os.path.relpath(paths[1], tmp_path)}\n{paths[4]}\n")
    got = collect_inputs(str(lst))
    assert [os.path.abspath(p) for p in got] == [
        os.path.abspath(paths[4]),
        os.path.abspath(paths[1]),
    ]  # order kept, dup dropped
    with pytest.raises(ValueError, match="not a folder"):
        collect_inputs(str(tmp_path / "nothing_here"))


def test_plan_ids_views_and_camera_list(tmp_path):
    cfg = BatchConfig(str(tmp_path), npy=True, gbuffer=True)
    specs = OrbitViews(4, elevations=(10, 40)).specs()
    assert [s["elevation"] for s in specs] == [10, 40, 10, 40]
    assert [s["azimuth"] - specs[0]["azimuth"] for s in specs] == [0, 90, 180, 270]
    jobs = plan([("a/x.obj", "a/x.obj"), ("b/x.obj", "b/x.obj"), ("c/y.ply", "y.ply")], specs, cfg)
    ids = [it.id for j in jobs for it in j.items]
    assert len(set(ids)) == 12 and ids[0] == "a+x_v000" and ids[4] == "b+x_v000" and ids[-1] == "y_v003"
    assert jobs[2].items[1].outputs == {"png": "y_v001.png", "npy": "y_v001.npy", "gbuffer": "y_v001.gbuffer.npy"}
    # Orbit cameras sit `distance` bounding radii from the bounding-sphere centre.
    cam = resolve_camera(specs[1], np.array([[0, 0, 0], [2, 2, 2]]), 64, 48)
    assert np.isclose(np.linalg.norm(np.subtract(cam.eye, (1, 1, 1))), 2.5 * np.sqrt(3), rtol=1e-12)
    assert (cam.width, cam.height) == (64, 48)
    f = tmp_path / "cams.json"
    f.write_text(
        json.dumps(
            {"cameras": [{"eye": [0, 1, 5], "target": [0, 0, 0], "fov_y_deg": 40}, {"azimuth": 30, "elevation": 20}]}
        )
    )
    c0, c1 = (resolve_camera(s, np.array([[-1, -1, -1], [1, 1, 1]]), 16, 16) for s in load_camera_list(f))
    assert c0.eye == (0, 1, 5) and c0.fov_y_deg == 40 and c1.fov_y_deg == 50
    f.write_text(json.dumps([{"target": [0, 0, 0]}]))
    with pytest.raises(ValueError, match="needs 'eye'"):
        load_camera_list(f)


# ------------------------------------------------------------------ in-process runs
def test_batch_matches_library_and_resumes(renderer, tmp_path, meshes):
    paths, _ = meshes
    mesh_paths = paths[:2]
    views = OrbitViews(3, elevations=(20, 45))
    out = tmp_path / "out"

    def run(settings=None):
        opts = dict(width=SIZE, height=40, npy=True, gbuffer=True, png_bits=16, renderer=renderer, quiet=True)
        return run_batch(mesh_paths, views, out, settings, **opts)

    s = run()
    assert (s["total"], s["ok"], s["failed"], s["rendered"], s["skipped"]) == (6, 6, 0, 6, 0)
    recs = _lines(out / MANIFEST)
    assert [r["id"] for r in recs] == [f"scene00{m}_v00{v}" for m in range(2) for v in range(3)]
    import imageio.v3 as iio

    from hbao_wgpu.scene import to_soup

    for r in recs:
        assert r["status"] == "ok" and r["error"] is None and set(r["outputs"]) == {"png", "npy", "gbuffer"}
        # No settings: the CLI's default radius, half of the framed bounding radius.
        assert r["settings"] == json.loads(json.dumps(Settings(radius=0.5, radius_unit="scene").__dict__))
        if renderer.has_timestamps:
            assert {"gbuffer", "hbao", "blur"} <= set(r["times_ms"])
        else:
            assert r["times_ms"] is None
        cam = Camera(**r["view"])
        soup = to_soup(r["mesh"])
        radius = 0.5 * bounding_radius(frame_bounds(soup))
        ref = renderer.render(soup, cam, Settings(radius=radius), intermediates=True)
        assert r["radius"] == ref.radius == pytest.approx(radius, rel=1e-12)
        assert min(r["load_ms"], r["render_ms"], r["write_ms"]) > 0
        ao = np.load(out / r["outputs"]["npy"])
        # Same device, same shaders, same inputs: the batch must reproduce the library call exactly.
        assert ao.dtype == np.float32 and np.array_equal(ao, ref.ao), r["id"]
        assert np.array_equal(np.load(out / r["outputs"]["gbuffer"]), ref.gbuffer)
        png = iio.imread(out / r["outputs"]["png"])
        assert png.dtype == np.uint16 and png.shape == (40, SIZE)
        assert np.array_equal(png, np.round(np.clip(ref.ao, 0, 1) * 65535).astype(np.uint16))
    # Resume: nothing to do.  Then a missing file re-renders only its item, and a
    # settings change re-renders everything (the item key covers the settings).
    s2 = run()
    assert (s2["skipped"], s2["rendered"]) == (6, 0)
    os.remove(out / "scene001_v002.npy")
    s3 = run()
    assert (s3["skipped"], s3["rendered"]) == (5, 1) and (out / "scene001_v002.npy").exists()
    s4 = run(Settings(radius=0.3))
    assert (s4["skipped"], s4["rendered"]) == (0, 6)
    assert len(_lines(out / MANIFEST)) == 6  # compacted: one line per item
    # An edited mesh file (new modification time) re-renders its own views only.
    st = os.stat(mesh_paths[0])
    os.utime(mesh_paths[0], ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    s5 = run(Settings(radius=0.3))
    assert (s5["skipped"], s5["rendered"]) == (3, 3)


# ------------------------------------------------------------------ faults (CLI)
def test_faults_are_recorded_and_the_batch_goes_on(renderer, tmp_path, meshes):
    paths, _ = meshes
    d = tmp_path / "in"
    d.mkdir()
    for p in paths[:2]:
        os.symlink(p, d / os.path.basename(p))
    _fault_meshes(d)
    p = _cli(
        str(d),
        "--out",
        str(tmp_path / "out"),
        "--views",
        "2",
        "--width",
        str(SIZE),
        "--height",
        str(SIZE),
        cwd=tmp_path,
    )
    assert p.returncode == 1, p.stderr
    assert "4 item(s) failed" in p.stderr and MANIFEST in p.stderr
    recs = {r["id"]: r for r in _lines(tmp_path / "out" / MANIFEST)}
    assert len(recs) == 8
    for v in range(2):
        assert recs[f"corrupt_v00{v}"]["status"] == "failed"
        assert "could not load mesh file" in recs[f"corrupt_v00{v}"]["error"]
        assert recs[f"nanvert_v00{v}"]["status"] == "failed"
        assert "NaN" in recs[f"nanvert_v00{v}"]["error"]
        assert recs[f"corrupt_v00{v}"]["outputs"] == {}
    good = [r for r in recs.values() if r["mesh"].endswith(("scene000.ply", "scene001.ply"))]
    assert len(good) == 4 and all(r["status"] == "ok" for r in good)
    import imageio.v3 as iio

    for r in good:
        assert iio.imread(tmp_path / "out" / r["outputs"]["png"]).shape == (SIZE, SIZE)
    assert not [f for f in os.listdir(tmp_path / "out") if f.startswith(("corrupt", "nanvert"))]


# ------------------------------------------------------------------ kill and resume (CLI)
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_killed_batch_resumes_with_every_output_whole(renderer, tmp_path, meshes, sig):
    _, folder = meshes
    out = tmp_path / "out"
    args = [
        folder,
        "--out",
        str(out),
        "--views",
        "5",
        "--elevations",
        "15,40",
        "--width",
        str(SIZE),
        "--height",
        str(SIZE),
        "--npy",
    ]
    # --throttle makes the 30-item run last ~3 s so the kill lands mid-run.
    proc = subprocess.Popen(
        [sys.executable, "-m", "hbao_wgpu.cli", "batch", *args, "--throttle", "0.1"],
        cwd=tmp_path,
        env=dict(os.environ),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,
    )
    manifest = out / MANIFEST
    t0 = time.time()
    while time.time() - t0 < 60 and proc.poll() is None:
        if manifest.exists() and manifest.read_text().count("\n") >= 6:
            break
        time.sleep(0.02)
    assert proc.poll() is None, (
        "the batch finished (or died) before it could be interrupted: " + proc.stderr.read().decode()
    )
    proc.send_signal(sig)
    rc = proc.wait(timeout=30)
    assert rc == (-signal.SIGKILL if sig == signal.SIGKILL else 130), proc.stderr.read().decode()
    done_before = len(read_manifest(str(manifest)))
    assert 6 <= done_before < 30
    p = _cli(*args, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["skipped"] >= done_before - 1  # at most the torn last record is redone
    assert summary["skipped"] + summary["rendered"] == 30 and summary["ok"] == 30
    recs = _lines(manifest)
    assert len(recs) == 30 and len({r["id"] for r in recs}) == 30 and all(r["status"] == "ok" for r in recs)
    import imageio.v3 as iio

    files = sorted(os.listdir(out))
    assert not [f for f in files if ".tmp" in f]
    for r in recs:
        png = iio.imread(out / r["outputs"]["png"])
        ao = np.load(out / r["outputs"]["npy"])
        assert png.shape == ao.shape == (SIZE, SIZE)
        # The PNG is the npy quantised to 8 bits: both files come from the same render, whole.
        assert np.array_equal(png, np.round(np.clip(ao, 0, 1) * 255).astype(np.uint8)), r["id"]


# ------------------------------------------------------------------ Dask
@pytest.mark.slow
def test_dask_local_cluster_matches_local_run(renderer, tmp_path, meshes):
    distributed = pytest.importorskip("distributed")
    paths, _ = meshes
    inputs = paths[:3]
    views = OrbitViews(2, elevations=(30,))
    local = run_batch(
        inputs, views, tmp_path / "local", width=SIZE, height=SIZE, npy=True, renderer=renderer, quiet=True
    )
    assert local["ok"] == 6
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        dsk = run_batch(inputs, views, tmp_path / "dask", width=SIZE, height=SIZE, npy=True, dask=client, quiet=True)
    assert (dsk["ok"], dsk["failed"]) == (6, 0)
    a, b = _lines(tmp_path / "local" / MANIFEST), _lines(tmp_path / "dask" / MANIFEST)
    assert [r["id"] for r in a] == [r["id"] for r in b]
    assert all(r["worker"].split(":")[1] != str(os.getpid()) for r in b)  # rendered in the worker processes
    for ra, rb in zip(a, b, strict=False):
        assert ra["view"] == rb["view"] and ra["outputs"] == rb["outputs"]
        # Same driver and shaders on every worker: the images must be identical.
        assert np.array_equal(
            np.load(tmp_path / "local" / ra["outputs"]["npy"]), np.load(tmp_path / "dask" / rb["outputs"]["npy"])
        ), ra["id"]
        assert (tmp_path / "local" / ra["outputs"]["png"]).read_bytes() == (
            tmp_path / "dask" / rb["outputs"]["png"]
        ).read_bytes()
