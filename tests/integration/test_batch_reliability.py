"""Batch reliability: unique, stable ids; one batch per folder; a full disk; read-only
media; a per-item time limit; views validated before rendering."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import time

import pytest

import hbao_wgpu.batch as batch_mod
import hbao_wgpu.batch.lock as lock_mod
import hbao_wgpu.batch.manifest as manifest_mod
import hbao_wgpu.batch.work as work_mod
from hbao_wgpu.batch import (
    MANIFEST,
    SHEET,
    SUMMARY,
    OrbitViews,
    OutputInUse,
    load_camera_list,
    mesh_id,
    plan,
    run_batch,
)
from hbao_wgpu.batch.lock import OutputLock
from hbao_wgpu.batch.planning import BatchConfig
from hbao_wgpu.batch.report import report_summary
from hbao_wgpu.cli import build_parser, main
from hbao_wgpu.validation.scenes import generate_meshes

SIZE = 24  # tiny images: these tests are about files and records, not pixels
VIEWS = OrbitViews(2, elevations=(30,))


def _lines(path):
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    assert text == "" or text.endswith("\n"), "the manifest ends in a torn record"
    return [json.loads(line) for line in text.splitlines()]


def _run(inputs, out, renderer, **kw):
    kw.setdefault("recursive", True)
    return run_batch(inputs, VIEWS, out, width=SIZE, height=SIZE, renderer=renderer, quiet=True, **kw)


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    """Four different meshes to copy under any names."""
    return generate_meshes(tmp_path_factory.mktemp("pool"), 4, seed=5)


def _place(root, pool, names):
    for src, name in zip(pool, names, strict=False):
        os.makedirs(os.path.dirname(os.path.join(root, name)) or root, exist_ok=True)
        shutil.copy(src, os.path.join(root, name))
    return str(root)


@pytest.fixture
def keep_sigterm():
    old = signal.getsignal(signal.SIGTERM)  # the CLI's batch makes SIGTERM raise KeyboardInterrupt
    yield
    signal.signal(signal.SIGTERM, old)


# ------------------------------------------------------------------ ids (no GPU)
def test_mesh_ids_are_injective():
    names = ["a/x.obj", "a_x.obj", "a+x.obj", "a~2bx.obj", "a x.obj", "a/x.ply.obj", "b/x.obj", "x-1.obj", "x.obj"]
    ids = [mesh_id(n) for n in names]
    assert len(set(ids)) == len(names), ids
    assert ids[0] == "a+x" and ids[1] == "a_x" and ids[6] == "b+x" and ids[7] == "x-1"
    assert all(c.isalnum() or c in "._-+~" for i in ids for c in i)  # safe in any file system


def test_duplicate_ids_are_refused(tmp_path):
    cfg = BatchConfig(str(tmp_path / "out"))
    with pytest.raises(ValueError, match=r"a/x\.obj.*b/x\.obj.*'x'"):
        plan(["a/x.obj", "b/x.obj"], VIEWS.specs(), cfg)
    with pytest.raises(ValueError, match="both write outputs"):
        run_batch([str(tmp_path / "a" / "x.obj"), str(tmp_path / "b" / "x.obj")], VIEWS, tmp_path / "out")
    assert not (tmp_path / "out").exists()  # refused before anything was made


# ------------------------------------------------------------------ ids (GPU)
def test_ids_are_stable_and_unique(renderer, tmp_path, pool):
    root = _place(tmp_path / "in", pool, ["a/x.ply", "b/x.ply", "x-1.ply"])
    out = tmp_path / "out"
    s = _run(root, out, renderer)
    assert (s["total"], s["ok"], s["failed"], s["outputs_written"]) == (6, 6, 0, 6)
    pngs = sorted(f for f in os.listdir(out) if f.endswith(".png") and f != SHEET)  # the items' own
    assert pngs == [f"{m}_v00{v}.png" for m in ("a+x", "b+x", "x-1") for v in range(2)]
    # Different meshes under one file name: different images (none overwrote another).
    a, b = ((out / f).read_bytes() for f in ("a+x_v000.png", "b+x_v000.png"))
    assert a != b
    # A new file with the same name renames nothing: the three earlier meshes are skipped.
    _place(tmp_path / "in", pool[3:], ["c/x.ply"])
    s2 = _run(root, out, renderer)
    assert (s2["total"], s2["skipped"], s2["rendered"], s2["ok"]) == (8, 6, 2, 8)
    assert {r["id"] for r in _lines(out / MANIFEST)} == {
        f"{m}_v00{v}" for m in ("a+x", "b+x", "c+x", "x-1") for v in range(2)
    }


def test_summary_counts_files(renderer, tmp_path, pool, monkeypatch):
    """A record that says ok over a file that is not there does not count as ok."""
    root = _place(tmp_path / "in", pool, ["m0.ply", "m1.ply"])
    real = work_mod.write_outputs

    def lying(item, arrays, cfg):
        return real(item, arrays, cfg) if item.id != "m1_v001" else {}

    monkeypatch.setattr(work_mod, "write_outputs", lying)
    s = _run(root, tmp_path / "out", renderer)
    assert (s["total"], s["ok"], s["missing"], s["missing_items"]) == (4, 3, 1, ["m1_v001"])
    assert (s["outputs_planned"], s["outputs_written"]) == (4, 3)
    assert report_summary(s, quiet=True, out=open(os.devnull, "w"), err=open(os.devnull, "w")) == 1


# ------------------------------------------------------------------ one batch per folder
def test_second_batch_on_one_folder_is_refused(tmp_path, pool, capsys, keep_sigterm):
    root = _place(tmp_path / "in", pool, ["m0.ply"])
    out = tmp_path / "out"
    out.mkdir()
    live = out / f"{MANIFEST}.tmp{os.getpid()}-1"  # the other run's manifest temporary
    live.write_text("{}\n")
    with OutputLock(str(out)):
        msg = f"output folder {out} is in use by another batch (pid {os.getpid()} on host {socket.gethostname()})"
        with pytest.raises(OutputInUse, match=msg.replace("(", r"\(").replace(")", r"\)")):
            run_batch(root, VIEWS, out, quiet=True)
        assert main(["batch", root, "--out", str(out), "--quiet"]) == 2
        assert "is in use by another batch" in capsys.readouterr().err
    assert live.exists()  # the refused run cleaned nothing up
    assert not (out / MANIFEST).exists()


# ------------------------------------------------------------------ full disk
def _enospc():
    return OSError(errno.ENOSPC, "No space left on device")


def test_full_disk_on_outputs_names_the_file(renderer, tmp_path, pool, monkeypatch):
    root = _place(tmp_path / "in", pool, ["m0.ply", "m1.ply"])
    out = tmp_path / "out"
    real, calls = work_mod.write_png, []

    def filling(path, *a, **kw):
        if f"{os.sep}.previews{os.sep}" in path:  # the contact sheet's thumbnails: not the items' outputs
            return real(path, *a, **kw)
        calls.append(path)
        if len(calls) > 2:  # the disk is full from the third PNG on
            raise _enospc()
        return real(path, *a, **kw)

    monkeypatch.setattr(work_mod, "write_png", filling)
    with pytest.raises(OSError, match=r"could not write .*m1_v000\.png: No space left") as ei:
        _run(root, out, renderer)
    assert ei.value.errno == errno.ENOSPC
    assert len(calls) == 3  # the batch stopped at the full disk instead of failing every item
    recs = {r["id"]: r for r in _lines(out / MANIFEST)}
    assert recs["m0_v000"]["status"] == recs["m0_v001"]["status"] == "ok"
    assert "m1_v000.png: No space left" in recs["m1_v000"]["error"]
    s = json.loads((out / SUMMARY).read_text())
    assert s["ok"] == 2 and "m1_v000.png" in s["error"]
    monkeypatch.setattr(work_mod, "write_png", real)  # space freed: the rerun completes the batch
    s2 = _run(root, out, renderer)
    assert (s2["skipped"], s2["rendered"], s2["ok"]) == (2, 2, 4)


def test_full_disk_on_the_manifest_keeps_it_whole(renderer, tmp_path, pool, monkeypatch):
    root = _place(tmp_path / "in", pool, ["m0.ply", "m1.ply"])
    out = tmp_path / "out"
    real_write, real_text, appended = manifest_mod._os_write, manifest_mod.write_text, []

    def filling(fd, data):
        appended.append(data)
        if len(appended) == 3:  # room for half of the third record only
            return real_write(fd, data[: len(data) // 2])
        if len(appended) > 3:
            raise _enospc()
        return real_write(fd, data)

    def no_room_for_manifest(path, text, fsync=False):
        if path.endswith(MANIFEST):
            raise _enospc()
        real_text(path, text, fsync=fsync)

    monkeypatch.setattr(manifest_mod, "_os_write", filling)
    monkeypatch.setattr(manifest_mod, "write_text", no_room_for_manifest)
    with pytest.raises(OSError, match=rf"could not append to the manifest .*{MANIFEST}.*record of m1_v000"):
        _run(root, out, renderer)
    assert [r["id"] for r in _lines(out / MANIFEST)] == ["m0_v000", "m0_v001"]  # whole records only
    s = json.loads((out / SUMMARY).read_text())
    assert s["ok"] == 2 and "could not append to the manifest" in s["error"]
    monkeypatch.setattr(manifest_mod, "_os_write", real_write)
    monkeypatch.setattr(manifest_mod, "write_text", real_text)
    s2 = _run(root, out, renderer)
    assert (s2["skipped"], s2["rendered"], s2["ok"]) == (2, 2, 4)


# ------------------------------------------------------------------ read-only media
def test_read_only_finished_batch_is_checked(renderer, tmp_path, pool, monkeypatch):
    root = _place(tmp_path / "in", pool, ["m0.ply", "m1.ply"])
    out = tmp_path / "out"
    _run(root, out, renderer)

    def files():  # every file under out/, the contact sheet's .previews/ included
        return {os.path.join(d, f): open(os.path.join(d, f), "rb").read() for d, _, fs in os.walk(out) for f in fs}

    before = files()

    def read_only(path):
        raise OSError(errno.EROFS, "Read-only file system", path)

    def no_write(*a, **kw):
        raise AssertionError("a check of a read-only batch must not write")

    monkeypatch.setattr(lock_mod, "_open_lock_file", read_only)
    monkeypatch.setattr(manifest_mod, "write_text", no_write)  # what write_named and the manifest rewrite call
    monkeypatch.setattr(batch_mod, "clean_temporaries", no_write)  # where run_batch looks it up
    s = _run(root, out, renderer)
    assert (s["ok"], s["rendered"], s["read_only"]) == (4, 0, True)
    assert files() == before
    os.remove(out / "m1_v001.png")
    with pytest.raises(OSError, match=r"cannot be written \(Read-only file system\): 1 of 4 items"):
        _run(root, out, renderer)


# ------------------------------------------------------------------ time limit
def slow_obj(path, faces=3_000_000):
    """An OBJ that takes trimesh seconds to parse (millions of 'f 1 2 3' lines, 24 MB):
    a file that loads too slowly, as a glTF with a deep node chain did."""
    with open(path, "w") as fh:
        fh.write("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        fh.write("f 1 2 3\n" * faces)
    return str(path)


@pytest.mark.timing
def test_item_time_limit_skips_a_slow_mesh(renderer, tmp_path, pool):
    root = _place(tmp_path / "in", pool, ["fast.ply", "fast2.ply"])
    slow_obj(tmp_path / "in" / "slow.obj")
    t0 = time.perf_counter()
    s = _run(root, tmp_path / "out", renderer, item_timeout_s=0.5)
    # Parsing slow.obj takes seconds; the limit is 0.5 s and the rest renders in a few seconds.
    assert time.perf_counter() - t0 < 20
    assert (s["ok"], s["failed"]) == (4, 2)
    errs = {f["id"]: f["error"] for f in s["failed_items"]}
    assert set(errs) == {"slow_v000", "slow_v001"}
    assert all("TimeoutError" in e and "time limit of 0.5 s" in e and "slow.obj" in e for e in errs.values())


# ------------------------------------------------------------------ views validated first (no GPU)
def test_camera_list_is_validated_like_the_flags(tmp_path):
    f = tmp_path / "cams.json"
    f.write_text('[{"azimuth": 10, "elevation": 20},\n {"azimuth": 10 "elevation": 20}]')
    with pytest.raises(ValueError, match=rf"camera list {f}: invalid JSON at line 2 column 17"):
        load_camera_list(f)
    cases = [
        ({"azimuth": 0, "elevation": 100}, ValueError, r"entry 0 elevation must be in \[-90, 90\] degrees"),
        ({"azimuth": 0, "elevation": 0, "width": "64"}, TypeError, "entry 0 width must be an integer"),
        ({"azimuth": 0, "elevation": 0, "distance": 1.0}, ValueError, r"distance must be > 1 bounding radius"),
        ({"azimuth": 0, "elevation": 0, "fov_y_deg": 0}, ValueError, r"fov_y_deg must be in \(0, 180\)"),
        ({"azimuth": 0, "elevaton": 0}, ValueError, "needs 'eye'"),
        ({"azimuth": 0, "elevation": 0, "elevaton": 0}, ValueError, r"unknown key\(s\) \['elevaton'\]"),
        ({"eye": [0, 0, 0], "target": [0, 0, 0]}, ValueError, "eye and target must differ"),
        # projections (docs/cameras.md): one a camera, each key checked
        ({"azimuth": 0, "elevation": 0, "ortho": {}, "fov_y_deg": 40}, ValueError, "fov_y_deg and ortho exclude"),
        ({"eye": [0, 0, 5], "ortho": {}}, ValueError, "entry 0 ortho needs half_width or half_height"),
        ({"eye": [0, 0, 5], "ortho": {"half_depth": 1}}, ValueError, r"ortho.half_depth: unknown key"),
        ({"eye": [0, 0, 5], "ortho": 2}, TypeError, "entry 0 ortho must be a table of half_width, half_height"),
        ({"eye": [0, 0, 5], "intrinsics": {"fx": 9, "fy": 9, "cx": 4}}, ValueError, "intrinsics needs cy"),
        (
            {"eye": [0, 0, 5], "intrinsics": {"fx": "9", "fy": 9, "cx": 4, "cy": 4}},
            TypeError,
            "entry 0 intrinsics.fx must be a number",
        ),
        (
            {"eye": [0, 0, 5], "intrinsics": {"fx": 9, "fy": 9, "cx": 4, "cy": 4, "convention": "dx"}},
            ValueError,
            r"intrinsics.convention must be one of \['opencv', 'opengl'\]",
        ),
        (  # a size in the entry: checked against it at once
            {"eye": [0, 0, 5], "intrinsics": {"fx": 9, "fy": 9, "cx": 4e4, "cy": 4}, "width": 8, "height": 8},
            ValueError,
            "entry 0: camera intrinsics cx = 40000.0 puts the principal point",
        ),
    ]
    for cam, kind, msg in cases:
        f.write_text(json.dumps([cam]))
        with pytest.raises(kind, match=msg):
            load_camera_list(f)


def test_bad_views_stop_before_rendering(tmp_path, pool, capsys, keep_sigterm):
    root = _place(tmp_path / "in", pool, ["m0.ply"])
    out = tmp_path / "out"
    assert main(["batch", root, "--out", str(out), "--fov", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("error") == 1 and "--fov" in err and "(0, 180)" in err
    assert main(["batch", root, "--out", str(out), "--elevations", "100"]) == 2
    assert "--elevations" in capsys.readouterr().err
    cams = tmp_path / "cams.json"
    cams.write_text(json.dumps([{"azimuth": 0, "elevation": 10, "height": "32"}]))
    assert main(["batch", root, "--out", str(out), "--cameras", str(cams)]) == 2
    assert "entry 0 height must be an integer" in capsys.readouterr().err
    assert not out.exists()  # nothing rendered, nothing recorded
    assert build_parser().parse_args(["batch", root, "--out", "o", "--item-timeout", "5"]).item_timeout == 5
