"""Issue #26, second round of hostile inputs, the parts that need no GPU: depths beyond
float32, CLI sizes of 0, camera lists that block or exhaust memory, the batch's lock
file, ids past the file system's name limit, outputs written on a full disk, resumes
that verify what they keep, geometry and file-size bounds, and messages that name
the file and say what to do."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

import hbao_wgpu
from hbao_wgpu import Camera
from hbao_wgpu.gbuffer import prepare_gbuffer, prepare_layer2

FLOAT32_MAX = float(np.finfo(np.float32).max)

CAM = Camera(width=4, height=3)
PACKAGE_ROOT = str(Path(hbao_wgpu.__file__).resolve().parent.parent)


def _gbuffer(depth_value=5.0):
    n = np.zeros((3, 4, 3))
    n[..., 2] = 1.0
    return n, np.full((3, 4), depth_value)


# ---------------------------------------------------------------- 1: depths beyond float32
@pytest.mark.parametrize("big", [3.5e38, 1e300])
@pytest.mark.parametrize("with_normals", [True, False], ids=["normals", "depth only"])
def test_linear_depth_beyond_float32_is_refused(big, with_normals):
    """1e300 and 3.5e38 passed the check, became inf on the GPU, and the bilateral blur
    spread them as NaN (16 pixels gave 80 NaN pixels)."""
    n, d = _gbuffer()
    d[1, 2] = big
    with pytest.raises(
        ValueError, match=r"'linear' depth .* at most 3\.4028235e\+38 .* 1 pixels \(first: row 1, column 2\)"
    ):
        prepare_gbuffer(n if with_normals else None, d, CAM, "linear")


def test_linear_depth_at_float32_max_is_kept_finite():
    n, d = _gbuffer()
    d[0, 0] = FLOAT32_MAX
    for normals in (n, None):
        g, _ = prepare_gbuffer(normals, d, CAM, "linear")
        assert np.isfinite(g).all() and g[0, 0, 3] == np.float32(FLOAT32_MAX)


def test_second_layer_beyond_float32_is_refused():
    n, d = _gbuffer()
    g, proj = prepare_gbuffer(n, d, CAM, "linear")
    d2 = np.full((3, 4), 10.0)
    d2[2, 3] = 1e300
    with pytest.raises(ValueError, match=r"'linear' depth .* at most .* 1 pixels"):
        prepare_layer2(d2, g, proj, "linear", 0.1)


def test_huge_and_tiny_normals_are_directions_not_background():
    """A normal of 1e200 overflowed its squared length and was stored as background
    (0, 0, 0) with a surface depth; one of 1e-200 underflowed to background."""
    n, d = _gbuffer()
    n[0, 0] = (0.0, 0.0, 1e200)
    n[0, 1] = (1e-200, 0.0, 1e-200)
    g, _ = prepare_gbuffer(n, d, CAM, "linear")
    assert np.isfinite(g).all()
    np.testing.assert_allclose(np.linalg.norm(g[..., :3], axis=-1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(np.abs(g[0, 1, :3]), [0.5**0.5, 0.0, 0.5**0.5], rtol=1e-6)


def test_background_depth_is_not_cast():
    """A background pixel (zero normal) may hold any finite depth: it is not cast to
    float32 (which overflowed, and raised under np.seterr(all='raise'))."""
    n, d = _gbuffer()
    n[2, 2] = 0.0
    d[2, 2] = 1e300
    g, _ = prepare_gbuffer(n, d, CAM, "linear")
    assert tuple(g[2, 2]) == (0.0, 0.0, 0.0, 1.0)


# ---------------------------------------------------------------- 2: CLI sizes of 0
@pytest.mark.parametrize("flag", ["--width", "--height"])
@pytest.mark.parametrize("value", ["0", "-3"])
def test_cli_size_0_is_refused(tmp_path, capsys, flag, value):
    """`render --width 0` wrote a 512-pixel side and exited 0 (`batch` and Camera refuse 0)."""
    from hbao_wgpu.cli import main

    out = tmp_path / "ao.png"
    assert main(["render", "--out", str(out), flag, value]) == 2
    err = capsys.readouterr().err
    assert f"{flag} must be an integer in [1, 16384], got {value}" in err, err
    assert not out.exists()
    scene = tmp_path / "s.toml"
    scene.write_text('[[mesh]]\nprimitive = "box"\n[[camera]]\neye = [2, 2, 2]\n')
    assert main(["render", str(scene), flag, value]) == 2  # with a scene file it was ignored
    assert f"{flag} cannot be used with a scene file" in capsys.readouterr().err


# ---------------------------------------------------------------- 4: camera lists read like scene files
LOAD_CAMERAS = """
import sys
from hbao_wgpu.batch import load_camera_list
try:
    load_camera_list(sys.argv[1])
except ValueError as e:
    print(e)
    sys.exit(3)
"""


def _isolated(code, *args, timeout=60.0, memory=4 << 30):
    """Run `code` in a fresh Python (the package under test importable) with 4 GiB of
    address space and a time limit: an input that blocks or eats memory fails the test
    instead of hanging it or the machine (as tests/cpu/test_inputs.py::run_isolated)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([PACKAGE_ROOT, os.environ.get("PYTHONPATH", "")])}

    def cap():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    try:
        return subprocess.run(
            [sys.executable, "-c", code, *map(str, args)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            preexec_fn=cap,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running after {timeout} s: the input blocked or never ended")


def test_fifo_camera_list_is_refused_not_waited_on(tmp_path):
    """`batch --cameras` naming a FIFO blocked forever."""
    fifo = tmp_path / "cams.json"
    os.mkfifo(fifo)
    r = _isolated(LOAD_CAMERAS, fifo)
    assert r.returncode == 3 and f"camera list must be a regular file, but {fifo}" in r.stdout, (r.stdout, r.stderr)


@pytest.mark.parametrize("target", ["/dev/zero", "/dev/urandom"])
def test_camera_list_linked_to_a_device_is_refused(tmp_path, target):
    """/dev/zero was read until a MemoryError (2.7 GB)."""
    link = tmp_path / "cams.json"
    link.symlink_to(target)
    r = _isolated(LOAD_CAMERAS, link)
    assert r.returncode == 3 and "not a regular file" in r.stdout, (r.stdout, r.stderr)


@pytest.mark.parametrize(
    "content, needle",
    [
        (b"[" * 100_000 + b"]" * 100_000, "nested more than 32 deep"),
        (b'[{"azimuth": 0, "elevation": 0, "x": ' + b"[" * 40 + b"]" * 40 + b"}]", "nested more than 32 deep"),
        (bytes(range(256)) * 4, "is not a UTF-8 text file (byte 128"),
        (b"[" + b" " * (16 << 20) + b"]", "too large (16777218 bytes); the limit is 16777216 bytes"),
    ],
    ids=["deep nesting", "deep value", "binary", "over 16 MiB"],
)
def test_unreadable_camera_lists_are_errors_naming_the_file(tmp_path, content, needle):
    """A deeply nested list gave a RecursionError traceback, a binary file a decode
    error without the file's name."""
    from hbao_wgpu.batch import load_camera_list

    p = tmp_path / "cams.json"
    p.write_bytes(content)
    with pytest.raises(ValueError) as e:
        load_camera_list(p)
    assert str(p) in str(e.value) and needle in str(e.value), str(e.value)


def test_camera_list_bound_is_a_setting(tmp_path, monkeypatch):
    from hbao_wgpu.batch import load_camera_list

    p = tmp_path / "cams.json"
    p.write_text('[{"azimuth": 0, "elevation": 10}]')
    assert len(load_camera_list(p)) == 1
    monkeypatch.setenv("HBAO_MAX_CAMERA_LIST_BYTES", "16")
    with pytest.raises(ValueError, match="too large .* the limit is 16 bytes .*HBAO_MAX_CAMERA_LIST_BYTES"):
        load_camera_list(p)
    monkeypatch.setenv("HBAO_MAX_CAMERA_LIST_BYTES", "lots")
    with pytest.raises(ValueError, match="HBAO_MAX_CAMERA_LIST_BYTES must be a positive integer, got 'lots'"):
        load_camera_list(p)


def test_cli_camera_list_fifo_exits_2(tmp_path):
    fifo = tmp_path / "cams.json"
    os.mkfifo(fifo)
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    code = (
        "import sys; from hbao_wgpu.cli import main; "
        "sys.exit(main(['batch', sys.argv[1], '--out', sys.argv[2], '--cameras', sys.argv[3], '--quiet']))"
    )
    r = _isolated(code, tmp_path / "m.obj", tmp_path / "out", fifo)
    assert r.returncode == 2 and "not a regular file" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_binary_list_file_names_the_file(tmp_path):
    from hbao_wgpu.batch import collect_inputs

    p = tmp_path / "meshes.txt"
    p.write_bytes(b"\xff\xfe" + bytes(range(256)))
    with pytest.raises(ValueError, match=rf"list file {p} is not a UTF-8 text file"):
        collect_inputs(p)


# ---------------------------------------------------------------- 9: nothing written through a link
def test_lock_file_that_leads_elsewhere_is_refused(tmp_path):
    """A symlink out/.batch.lock had its target truncated and overwritten."""
    from hbao_wgpu.batch.lock import OutputLock

    out, target = tmp_path / "out", tmp_path / "precious.txt"
    out.mkdir()
    target.write_text("keep me")
    (out / ".batch.lock").symlink_to(target)
    with pytest.raises(OSError, match=r"\.batch\.lock is a symbolic link .*remove it"):
        with OutputLock(str(out)):
            pass
    assert target.read_text() == "keep me"
    (out / ".batch.lock").unlink()
    os.link(target, out / ".batch.lock")  # a hard link: another name of the same file
    with pytest.raises(OSError, match=r"\.batch\.lock is a hard link"):
        with OutputLock(str(out)):
            pass
    assert target.read_text() == "keep me"
    (out / ".batch.lock").unlink()
    with OutputLock(str(out)) as lock:  # a plain lock file is made and used
        assert lock.fd is not None and not lock.read_only


def test_batch_refuses_a_linked_lock_before_anything_is_written(tmp_path, capsys):
    from hbao_wgpu.cli import main

    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    out, target = tmp_path / "out", tmp_path / "precious.txt"
    out.mkdir()
    target.write_text("keep me")
    (out / ".batch.lock").symlink_to(target)
    assert main(["batch", str(tmp_path / "m.obj"), "--out", str(out), "--quiet"]) == 2
    assert "is a symbolic link" in capsys.readouterr().err
    assert target.read_text() == "keep me" and sorted(os.listdir(out)) == [".batch.lock"]


def test_manifest_link_is_not_followed(tmp_path):
    """manifest.jsonl as a symlink: neither read (to /dev/zero it never ended) nor appended to."""
    from hbao_wgpu.batch.manifest import ManifestWriter, read_manifest

    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    link = tmp_path / "manifest.jsonl"
    link.symlink_to(target)
    with pytest.raises(OSError, match="manifest .* is a symbolic link .* never followed"):
        ManifestWriter(str(link))
    with pytest.raises(OSError, match="is a symbolic link"):
        read_manifest(str(link))
    link.unlink()
    link.symlink_to("/dev/zero")
    with pytest.raises(OSError, match="is a symbolic link"):
        read_manifest(str(link))
    assert target.read_text() == "keep me\n"


def test_atomic_writes_do_not_follow_a_planted_temporary(tmp_path):
    """An output's temporary is created exclusively: a symlink planted under its name is
    replaced, its target untouched; the output itself, a symlink, is replaced too."""
    import threading

    from hbao_wgpu.files import write_png, write_text

    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    out = tmp_path / "ao.png"
    (tmp_path / f"ao.png.tmp{os.getpid()}-{threading.get_ident()}.png").symlink_to(target)
    write_png(str(out), np.zeros((4, 4)))
    assert target.read_text() == "keep me" and out.read_bytes().startswith(b"\x89PNG")
    link = tmp_path / "summary.json"
    link.symlink_to(target)
    write_text(str(link), "{}")
    assert target.read_text() == "keep me" and not link.is_symlink() and link.read_text() == "{}"


# ---------------------------------------------------------------- 10: ids within the name limit
def test_long_names_give_short_injective_ids():
    """30 CJK characters became a 270-character id and a 240-byte ASCII name stayed
    240: both failed with "File name too long" after rendering."""
    from hbao_wgpu.batch import mesh_id
    from hbao_wgpu.batch.planning import MAX_ID_LENGTH

    cjk = "\u6f22" * 30 + ".obj"
    names = [cjk, "\u6f22" * 29 + "\u5b57.obj", "a" * 240 + ".obj", "a" * 239 + "b.obj", "a" * 241 + ".obj"]
    names += ["d/" * 100 + "x.obj", "d/" * 100 + "y.obj", "short.obj"]
    ids = [mesh_id(n) for n in names]
    assert len(set(ids)) == len(ids), ids
    assert all(len(i) <= MAX_ID_LENGTH and i.isascii() for i in ids)
    assert all(len(f"{i}_v000.gbuffer.npy.tmp4194304-140737488355328.npy".encode()) < 255 for i in ids)
    assert ids[-1] == "short"  # a short name keeps its id
    assert "~~" in ids[0] and "~~" not in mesh_id("a~~b.obj")  # '~' is escaped: '~~' only marks a cut id
    assert mesh_id(cjk) == ids[0]  # stable


def test_plan_of_long_names_fits_the_file_system(tmp_path):
    from hbao_wgpu.batch import OrbitViews, plan
    from hbao_wgpu.batch.planning import BatchConfig

    cfg = BatchConfig(str(tmp_path), gbuffer=True, npy=True)
    jobs = plan(["\u6f22" * 30 + ".obj", "a" * 240 + ".obj"], OrbitViews(2).specs(), cfg)
    for j in jobs:
        for it in j.items:
            for name in it.outputs.values():
                (tmp_path / name).write_bytes(b"x")  # no "File name too long"


# ---------------------------------------------------------------- 13: advice that works
def test_extension_only_clash_gets_advice_that_works(tmp_path):
    """m.obj and m.stl in one folder: the advice (a common parent, a list file) was
    refused too.  Now it says to rename or move one, and doing so works."""
    from hbao_wgpu.batch import OrbitViews, collect_named_inputs, plan
    from hbao_wgpu.batch.planning import BatchConfig

    for ext in ("obj", "stl"):
        (tmp_path / f"m.{ext}").write_text("x")
    cfg = BatchConfig(str(tmp_path / "out"))
    specs = OrbitViews(1).specs()
    with pytest.raises(ValueError, match="differ only in the extension.*rename one of them.*subfolder") as e:
        plan(collect_named_inputs(str(tmp_path)), specs, cfg)
    assert "list file" not in str(e.value) and "common parent" not in str(e.value)
    (tmp_path / "stl").mkdir()
    os.rename(tmp_path / "m.stl", tmp_path / "stl" / "m.stl")  # the advice
    jobs = plan(collect_named_inputs(str(tmp_path), recursive=True), specs, cfg)
    assert sorted(j.items[0].id for j in jobs) == ["m_v000", "stl+m_v000"]


# ---------------------------------------------------------------- 15: messages that name the file
def test_output_under_a_file_names_it(tmp_path, capsys):
    """An output whose parent is a file said "[Errno 17] File exists"."""
    from hbao_wgpu.batch import run_batch
    from hbao_wgpu.files import write_png

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError, match=rf"{blocker} is a file, not a folder: choose an output path in a folder"):
        write_png(str(blocker / "sub" / "ao.png"), np.zeros((2, 2)))
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(OSError, match=rf"cannot make the output folder .*{blocker} is a file.*give --out"):
        run_batch(str(tmp_path / "m.obj"), 1, str(blocker), quiet=True)
    assert blocker.read_text() == "x"


def test_scene_scale_beyond_float32_names_the_file_and_mesh(tmp_path):
    """`scale = 1e300` failed at render time without naming the file or mesh."""
    from hbao_wgpu.scenefile import load_scene

    p = tmp_path / "big.toml"
    p.write_text(
        '[[mesh]]\nprimitive = "box"\n[[mesh]]\nprimitive = "sphere"\nscale = 1e300\n[[camera]]\neye = [2, 2, 2]\n'
    )
    with pytest.raises(
        ValueError, match=r"big\.toml: \[\[mesh\]\] #2 \(primitive sphere\): .* beyond float32 .*smaller scale"
    ):
        load_scene(p)


# ---------------------------------------------------------------- 8: out of memory on the command line
def test_cli_out_of_memory_is_one_line(tmp_path, capsys, monkeypatch):
    """The CLI out of memory (8192^2 under an address-space cap) printed a traceback."""
    import hbao_wgpu.cli as cli

    def no_memory(args):
        raise MemoryError("Unable to allocate 1.00 GiB for an array with shape (8192, 8192, 4)")

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_func(parser(), no_memory))
    assert cli.main(["render", "--width", "8192", "--height", "8192"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("hbao-wgpu: error: out of memory (Unable to allocate 1.00 GiB") and "smaller --width" in err


def _with_func(parser, func):
    """`parser` with every subcommand running `func` (a render that runs out of memory)."""
    for action in parser._subparsers._group_actions:
        for sub in action.choices.values():
            sub.set_defaults(func=func)
    return parser


# ---------------------------------------------------------------- 5: what a scene file can build
@pytest.mark.timing
def test_scene_geometry_is_bounded_before_it_is_built(tmp_path, monkeypatch):
    """18,866 bytes of scene file (400 spheres at subdivision 6: 32.8 M triangles) took
    13.6 GB and 171 s; the 1 MiB cap bounds the file, not what it builds."""
    import time

    from hbao_wgpu.scenefile import load_scene

    p = tmp_path / "many.toml"
    p.write_text(
        "".join(f'[[mesh]]\nprimitive = "sphere"\nsubdivisions = 6\ntranslate = [{i}, 0, 0]\n' for i in range(400))
        + "[[camera]]\neye = [2, 2, 2]\n"
    )
    monkeypatch.setattr(trimesh.creation, "icosphere", lambda **kw: pytest.fail("built before the bound was checked"))
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"many\.toml: \[\[mesh\]\]: its primitives would make 32,768,000 triangles, "
                       r"more than the limit of 10,000,000 .*HBAO_MAX_SCENE_TRIANGLES"):  # fmt: skip
        load_scene(p)
    assert time.perf_counter() - t0 < 5


def test_scene_file_meshes_count_and_load_once(tmp_path, monkeypatch):
    """Mesh files count towards the bound as they load; a file named by many [[mesh]]
    tables is read once."""
    import hbao_wgpu.scene as scene_mod
    from hbao_wgpu.scenefile import load_scene

    trimesh.creation.icosphere(subdivisions=2).export(tmp_path / "ball.ply")  # 320 triangles
    p = tmp_path / "balls.toml"
    p.write_text("".join(f'[[mesh]]\nfile = "ball.ply"\ntranslate = [{i}, 0, 0]\n' for i in range(30))
                 + "[[camera]]\neye = [2, 2, 2]\n")  # fmt: skip
    real, loads = scene_mod._as_trimesh, []
    monkeypatch.setattr(scene_mod, "_as_trimesh", lambda obj: loads.append(obj) or real(obj))
    scene = load_scene(p)
    assert len(loads) == 1 and len(scene.meshes) == 30 and sum(len(m.faces) for m in scene.meshes) == 9600
    assert not np.shares_memory(scene.meshes[0].vertices, scene.meshes[1].vertices)
    monkeypatch.setenv("HBAO_MAX_SCENE_TRIANGLES", "5000")
    with pytest.raises(ValueError, match=r"with ball\.ply \(balls\.toml: \[\[mesh\]\] #16\) its meshes hold 5,120 "):
        load_scene(p)


# ---------------------------------------------------------------- 6: mesh files bounded before parsing
SPARSE = """
import sys, time
from hbao_wgpu.scene import to_soup
t0 = time.perf_counter()
try:
    to_soup(sys.argv[1])
except ValueError as e:
    print(e)
    print(f"seconds {time.perf_counter() - t0:.2f}")
    sys.exit(3)
"""


@pytest.mark.parametrize("ext, size", [("obj", 2 << 30), ("stl", 1 << 30), ("ply", 3 << 30), ("off", 200 << 20)])
def test_mesh_file_over_its_format_bound_is_refused_before_parsing(tmp_path, ext, size):
    """A 2 GB zero-filled OBJ took 4.25 GB and 40 s before "no triangle meshes"; a 1 GB
    STL 2.15 GB.  (Sparse files: nothing is written to disk.)"""
    f = tmp_path / f"zeros.{ext}"
    with open(f, "wb") as fh:
        fh.truncate(size)
    r = _isolated(SPARSE, f, timeout=60)
    assert r.returncode == 3 and "is too large to parse" in r.stdout and "HBAO_MAX_MESH_PARSE_BYTES" in r.stdout, (
        r.stdout,
        r.stderr,
    )
    assert float(r.stdout.split("seconds ")[1]) < 2


def test_mesh_file_bound_is_a_setting(tmp_path, monkeypatch):
    from hbao_wgpu import bounds, to_soup

    f = tmp_path / "tri.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n" + "# padding\n" * 100)
    assert len(to_soup(f).faces) == 1
    assert bounds.max_mesh_file_bytes(str(f)) == (8 << 30) // 24
    monkeypatch.setitem(bounds.LIMITS, "mesh_parse_bytes", 24 * 1000)  # OBJ: 1000 bytes
    with pytest.raises(ValueError, match=r"tri\.obj is too large to parse: 1,032 bytes of OBJ, more than the 1,000"):
        to_soup(f)
    monkeypatch.setenv("HBAO_MAX_MESH_PARSE_BYTES", str(1 << 30))  # the variable wins
    assert len(to_soup(f).faces) == 1


def test_format_factors_tell_binary_from_ascii(tmp_path):
    from hbao_wgpu.bounds import mesh_format

    m = trimesh.creation.box()
    for ext, ascii_kw, want in (("ply", {"encoding": "ascii"}, "ply-ascii"), ("ply", {}, "ply"), ("stl", {}, "stl")):
        path = tmp_path / f"m_{want}.{ext}"
        m.export(path, **ascii_kw)
        assert mesh_format(str(path)) == want
    path = tmp_path / "a.stl"
    m.export(path, file_type="stl_ascii")
    assert mesh_format(str(path)) == "stl-ascii"


# ---------------------------------------------------------------- 11: a full disk, quietly
def test_full_disk_prints_no_traceback_noise(tmp_path):
    """imageio wrote the PNG itself and, on a full disk, its destructor printed
    "Exception ignored ... OSError: [Errno 28]" after the error had been handled."""
    code = """
import errno, gc, os, sys
import numpy as np
import hbao_wgpu.files as files
def full(fd, data):
    raise OSError(errno.ENOSPC, "No space left on device")
files.os.write = full
try:
    files.write_png(sys.argv[1], np.zeros((64, 64)))
except OSError as e:
    print("raised", e.errno)
gc.collect()
print("left", sorted(os.listdir(os.path.dirname(sys.argv[1]))))
"""
    r = _isolated(code, tmp_path / "ao.png")
    assert "raised 28" in r.stdout and "left []" in r.stdout, (r.stdout, r.stderr)
    assert "Exception ignored" not in r.stderr and "Traceback" not in r.stderr, r.stderr


# ---------------------------------------------------------------- 12: a resume verifies what it keeps
def test_resume_verifies_what_it_keeps(tmp_path):
    """A gbuffer.npy replaced by random bytes of the same size was kept and the run exited 0."""
    from hbao_wgpu.batch import item_complete, plan, view_specs
    from hbao_wgpu.batch.planning import BatchConfig
    from hbao_wgpu.batch.work import write_outputs

    cfg = BatchConfig(str(tmp_path), npy=True, gbuffer=True)
    (item,) = plan(["/nowhere/m.ply"], view_specs(1), cfg)[0].items
    sums = write_outputs(item, {"ao": np.full((8, 8), 0.5), "gbuffer": np.ones((8, 8, 4))}, cfg)
    rec = {"id": item.id, "status": "ok", "key": item.key, "outputs": item.outputs, "checksums": sums}
    assert set(sums) == {"png", "npy", "gbuffer"} and item_complete(item, rec, str(tmp_path))
    g = tmp_path / item.outputs["gbuffer"]
    size = g.stat().st_size
    g.write_bytes(np.random.default_rng(1).bytes(size))  # same size, other bytes
    assert not item_complete(item, rec, str(tmp_path))
    assert not item_complete(item, {k: v for k, v in rec.items() if k != "checksums"}, str(tmp_path))


# ---------------------------------------------------------------- 6: what a mesh file reads besides itself
def _gltf_with_buffer(folder, uri):
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": uri, "byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "max": [1, 1, 0], "min": [0, 0, 0]}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    import json

    p = folder / f"m_{abs(hash(uri)) % 10**8}.gltf"
    p.write_text(json.dumps(doc))
    return p


def test_mesh_assets_are_bounded(tmp_path):
    """A glTF's buffer named after a FIFO in its folder was waited on forever; one of
    100 GB (sparse) was read; '../' and a symlink out of the folder are not followed
    whatever the trimesh version."""
    from hbao_wgpu import to_soup

    trimesh.creation.box().export(tmp_path / "box.gltf")  # a .gltf and its .bin: still loads
    assert len(to_soup(tmp_path / "box.gltf").faces) == 12
    os.mkfifo(tmp_path / "fifo.bin")
    with open(tmp_path / "huge.bin", "wb") as fh:
        fh.truncate(100 << 30)
    (tmp_path / "zero.bin").symlink_to("/dev/zero")
    cases = {"fifo.bin": "not a regular file", "huge.bin": "more than the", "zero.bin": "inside"}
    cases["../../../../../../../dev/zero"] = "inside"
    for uri, needle in cases.items():
        r = _isolated(SPARSE, _gltf_with_buffer(tmp_path, uri), timeout=60)
        assert r.returncode == 3 and needle in r.stdout, (uri, r.stdout, r.stderr)


def test_batch_plan_is_bounded(tmp_path, monkeypatch):
    """A camera list of 400,000 entries over a folder of meshes made a plan of 0.75 KB
    an item without bound; over the bound batch_items it is refused before planning."""
    import hbao_wgpu.batch as batch_mod

    for k in range(3):
        (tmp_path / f"m{k}.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    monkeypatch.setattr(batch_mod, "plan", lambda *a, **k: pytest.fail("planned before the bound was checked"))
    monkeypatch.setenv("HBAO_MAX_BATCH_ITEMS", "20")
    with pytest.raises(ValueError, match=r"3 meshes x 8 views = 24 items, more than the 20 .*HBAO_MAX_BATCH_ITEMS"):
        batch_mod.run_batch(str(tmp_path), 8, tmp_path / "out", quiet=True)
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- 7: loads that can be stopped and bounded
def _slow_obj(path, faces):
    with open(path, "w") as fh:
        fh.write("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        fh.write("f 1 2 3\n" * faces)
    return str(path)


@pytest.mark.timing
def test_loader_process_stops_a_slow_load_and_bounds_memory(tmp_path, monkeypatch):
    """The batch's loader process: a load over its time limit is stopped (the process
    killed; the next load starts a new one), one over loader_memory_bytes fails as a
    MemoryError naming the bound (it was "not a valid OBJ file ()"), and it goes on
    loading afterwards."""
    import time

    from hbao_wgpu.batch.loader import Loader

    small = tmp_path / "tri.obj"
    small.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    slow = _slow_obj(tmp_path / "slow.obj", 6_000_000)  # 48 MB: seconds and about 1 GB to parse
    monkeypatch.setenv("HBAO_MAX_LOADER_MEMORY_BYTES", str(1 << 30))  # the child starts in 0.3 GB
    loader = Loader()
    try:
        assert len(loader.load(str(small), 60).faces) == 1
        pid = loader.proc.pid
        t0 = time.perf_counter()
        with pytest.raises(TimeoutError, match="time limit of 0.2 s .* the load was stopped"):
            loader.load(slow, 0.2)
        assert time.perf_counter() - t0 < 2 and loader.proc is None
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)  # the process that was loading is gone
        with pytest.raises(MemoryError, match="needs more memory than the loader may take .*HBAO_MAX_LOADER_MEMORY"):
            loader.load(slow, 120)
        assert len(loader.load(str(small), 60).faces) == 1
        with pytest.raises(ValueError, match="mesh file not found"):
            loader.load(str(tmp_path / "none.obj"), 60)
    finally:
        loader.close()


# ---------------------------------------------------------------- the final hostile pass
# What a fresh pass of hostile inputs against the fixes above still found
# (/tmp/audit/harness.py; each test fails on 6e57265).
def test_bound_given_as_inf_is_an_error(monkeypatch):
    """HBAO_MAX_MESH_PARSE_BYTES=inf printed an OverflowError traceback."""
    from hbao_wgpu import bounds

    for text in ("inf", "-inf", "1e400"):
        monkeypatch.setenv("HBAO_MAX_MESH_PARSE_BYTES", text)
        with pytest.raises(ValueError, match=f"HBAO_MAX_MESH_PARSE_BYTES must be a positive integer, got '{text}'"):
            bounds.limit("mesh_parse_bytes")


@pytest.mark.timing
def test_orbit_view_count_is_bounded(monkeypatch):
    """--views 1000000000 built the list of views until memory ran out (3.8 GB, then
    "out of memory" under a 4 GiB cap) before the batch_items bound was checked."""
    import time

    from hbao_wgpu.batch import OrbitViews

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"--views\) 1,000,000,000 is more than the 5,000,000 items .*HBAO_MAX_BATCH"):
        OrbitViews(1_000_000_000)
    assert time.perf_counter() - t0 < 1.0
    monkeypatch.setenv("HBAO_MAX_BATCH_ITEMS", "3")
    with pytest.raises(ValueError, match="4 is more than the 3 items"):
        OrbitViews(4)
    assert [s["elevation"] for s in OrbitViews(3, elevations=(10, 40)).specs()] == [10, 40, 10]


@pytest.mark.parametrize("address", ["local:0", "local:-3", "local:abc", "local:", "local:65"])
def test_dask_local_workers_are_checked(tmp_path, address):
    """--dask local:-3 (and local:0) waited for workers for ever; the address is
    checked before anything is planned or written."""
    from hbao_wgpu.batch import run_batch

    mesh = tmp_path / "tri.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(ValueError, match=r"local:N needs N, the number of local worker processes, .* in \[1, 64\]"):
        run_batch(str(mesh), 1, tmp_path / "out", dask=address)
    assert not (tmp_path / "out").exists()


def test_dask_scheduler_named_localhost_is_not_a_local_cluster():
    """ "localhost:8786" (a scheduler's address) was read as local:8786: 8786 worker processes."""
    from hbao_wgpu.batch.dask_runner import local_workers

    assert local_workers("localhost:8786") is None and local_workers("tcp://localhost:8786") is None
    assert local_workers("local") == 2 and local_workers("local:4") == 4 and local_workers(None) is None


@pytest.mark.timing
def test_glob_does_not_follow_symlink_loops(tmp_path):
    """`batch 'in/**/*.obj'` with two links to '.' in the folder ran for ever (glob.glob
    follows symlinked folders); '**' now walks as --recursive does."""
    import time

    from hbao_wgpu.batch.inputs import collect_named_inputs

    (tmp_path / "in" / "a").mkdir(parents=True)
    for p in ("in/top.obj", "in/a/deep.obj", "in/.hidden.obj", "in/a/notes.txt"):
        (tmp_path / p).write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    for name, target in (("l1", "."), ("l2", "."), ("l3", "..")):
        os.symlink(target, tmp_path / "in" / name)
    root = str(tmp_path / "in")
    t0 = time.perf_counter()
    got = collect_named_inputs(os.path.join(root, "**", "*.obj"))
    assert time.perf_counter() - t0 < 5.0
    assert [name for _, name in got] == [os.path.join("a", "deep.obj"), "top.obj"]
    assert [name for _, name in collect_named_inputs(os.path.join(root, "**"))] == [
        os.path.join("a", "deep.obj"),
        os.path.join("a", "notes.txt"),
        "top.obj",
    ]  # a trailing '**' matches files, as glob.glob's did
    assert [name for _, name in collect_named_inputs(os.path.join(root, "*.obj"))] == ["top.obj"]


def test_glb_chunk_beyond_the_file_is_invalid(tmp_path):
    """A 40-byte GLB declaring a 4 GB JSON chunk was "out of memory loading mesh file"
    under an address-space limit (trimesh asks for the declared length at once)."""
    import struct

    from hbao_wgpu.scene import to_soup

    bad = tmp_path / "m.glb"
    bad.write_bytes(b"glTF" + struct.pack("<III", 2, 40, 0xFFFFFF00) + b"JSON" + b"{}" * 10)
    with pytest.raises(ValueError, match=r"m.glb: not a valid GLB file \(the chunk at byte 12 declares 4,294,967,040"):
        to_soup(str(bad))
    good = tmp_path / "box.glb"
    trimesh.creation.box().export(str(good))
    assert len(to_soup(str(good)).faces) == 12


def test_cli_gpu_allocation_failure_is_one_line(capsys, monkeypatch):
    """--width 16384 --height 16384 under a 4 GiB address space printed a traceback:
    wgpu-native reports the texture it cannot allocate as a GPUValidationError "Not
    enough memory left", not as a MemoryError.  Other validation errors still raise."""
    import wgpu

    import hbao_wgpu.cli as cli

    msg = "Validation Error\n\nCaused by:\n  In wgpuDeviceCreateTexture\n    Not enough memory left.\n"

    def fails(args):
        raise wgpu.GPUValidationError(msg)

    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda: _with_func(parser(), fails))
    assert cli.main(["render", "--width", "16384", "--height", "16384"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("hbao-wgpu: error: out of GPU memory (") and "Not enough memory left" in err

    msg = "Validation Error\n\nCaused by:\n  In wgpuQueueSubmit\n    something else\n"
    with pytest.raises(wgpu.GPUValidationError):
        cli.main(["render"])


@pytest.mark.parametrize("line", ['directions = "many"', 'blur = ["a"]', "attenuation = 3"])
def test_scene_settings_of_a_wrong_type_name_the_file(tmp_path, line):
    """`directions = "many"` in a scene file's [settings] was a TypeError traceback on
    the command line (the CLI reports ValueErrors)."""
    from hbao_wgpu.scenefile import load_scene

    f = tmp_path / "s.toml"
    f.write_text(f'[settings]\n{line}\n[[mesh]]\nprimitive = "box"\n[[camera]]\neye = [2, 2, 2]\n')
    with pytest.raises(ValueError, match=r"s.toml: \[settings\]: settings\.\w+ must be"):
        load_scene(f)


def test_camera_list_count_is_bounded_before_validation(tmp_path, monkeypatch):
    """200,000 camera list entries (7 MB) with HBAO_MAX_BATCH_ITEMS=1000 were all made
    into Cameras (minutes) before the bound refused them; now the count is checked first."""
    import json
    import time

    from hbao_wgpu.batch import run_batch

    mesh = tmp_path / "tri.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    cams = tmp_path / "cams.json"
    cams.write_text(json.dumps([{"azimuth": i % 360, "elevation": 10} for i in range(200_000)]))
    monkeypatch.setenv("HBAO_MAX_BATCH_ITEMS", "1000")
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"cams.json: 1 meshes x 200,000 views = 200,000 items, more than the 1,000"):
        run_batch(str(mesh), str(cams), tmp_path / "out")
    assert time.perf_counter() - t0 < 5.0 and not (tmp_path / "out").exists()


def test_manifest_lines_that_are_not_records_are_dropped(tmp_path):
    """A manifest line nested 100,000 deep was a RecursionError traceback, and a record
    whose id is a list a TypeError; both are bad lines, dropped like a torn one."""
    from hbao_wgpu.batch.manifest import read_manifest_state

    m = tmp_path / "manifest.jsonl"
    good = '{"id": "a_v000", "status": "ok"}\n'
    m.write_text(good + "[" * 100_000 + "]" * 100_000 + "\n" + '{"id": ["x"]}\n' + '{"id": 3}\n')
    recs, dirty = read_manifest_state(str(m))
    assert list(recs) == ["a_v000"] and dirty


def test_scene_primitive_of_a_wrong_type_names_the_file(tmp_path):
    """`primitive = ["box"]` was a TypeError traceback (unhashable type: 'list')."""
    from hbao_wgpu.scenefile import load_scene

    f = tmp_path / "s.toml"
    f.write_text('[[mesh]]\nprimitive = ["box"]\n[[camera]]\neye = [2, 2, 2]\n')
    with pytest.raises(ValueError, match=r"s.toml: \[\[mesh\]\] #1.primitive must be one of box, sphere"):
        load_scene(f)


@pytest.mark.parametrize("with_normals", [True, False], ids=["normals", "depth only"])
def test_gbuffer_larger_than_the_largest_image_is_refused(with_normals):
    """A (100000, 100000) depth (a broadcast view of one value: no memory of its own)
    was a numpy MemoryError for 74.5 GiB, not an error about its size."""
    depth = np.broadcast_to(np.float32(5.0), (100_000, 100_000))
    normals = np.broadcast_to(np.float32(1.0), (100_000, 100_000, 3)) if with_normals else None
    with pytest.raises(ValueError, match=r"must be at most 16384 pixels a side, got shape \(100000, 100000"):
        prepare_gbuffer(normals, depth, CAM, "linear")


def test_lock_file_that_is_a_folder_says_what_to_do(tmp_path):
    """out/.batch.lock as a folder was "[Errno 21] Is a directory: 'out/.batch.lock'"."""
    from hbao_wgpu.batch.lock import LOCK_FILE, OutputLock

    (tmp_path / LOCK_FILE).mkdir()
    with pytest.raises(OSError, match=r"\.batch\.lock is a folder: a batch writes its lock there .* remove it"):
        with OutputLock(str(tmp_path)):
            pass


@pytest.mark.parametrize("name", ["summary.json", "contact_sheet.png", "index.html"])
def test_fixed_output_names_that_are_folders(tmp_path, name):
    """out/summary.json as a folder failed with "[Errno 21] Is a directory" after every
    item had been rendered; now before the first one (no renderer is asked for)."""
    from hbao_wgpu.batch import run_batch

    mesh = tmp_path / "tri.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "out" / name).mkdir(parents=True)
    with pytest.raises(OSError, match=f"{name} is a folder: the batch writes its {name} there at the end; remove it"):
        run_batch(str(mesh), 1, tmp_path / "out", width=16, height=16, renderer=object(), quiet=True)
    assert sorted(os.listdir(tmp_path / "out")) == [".batch.lock", name]
