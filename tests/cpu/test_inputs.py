"""What the project reads: TriangleSoup's own checks, mesh files (garbage, NaN data,
FIFOs, folders), scene files that hang, exhaust memory or fail to parse, and scene
graphs deep enough to make a naive flattening take hours.  No GPU needed: every
failure here happens before a renderer is asked for."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

import hbao_wgpu
from hbao_wgpu import TriangleSoup, to_soup
from hbao_wgpu.scene import scene_parts
from hbao_wgpu.scenefile import load_scene

TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float64)
PACKAGE_ROOT = str(Path(hbao_wgpu.__file__).resolve().parent.parent)


def run_isolated(code: str, *args, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run `code` in a fresh Python (the package under test importable) with 4 GiB of
    address space and a time limit: an input that blocks or eats memory fails the
    test instead of hanging it or the machine."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([PACKAGE_ROOT, os.environ.get("PYTHONPATH", "")])}

    def limit():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    try:
        return subprocess.run(
            [sys.executable, "-c", code, *map(str, args)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            preexec_fn=limit,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running after {timeout} s: the input blocked or never ended")


# ---------------------------------------------------------------- TriangleSoup


def _soup_cases():
    nan, inf, huge = TRI.copy(), TRI.copy(), TRI.copy()
    nan[1, 0], inf[2, 2], huge[0, 1] = np.nan, -np.inf, 1e39
    f = np.array([[0, 1, 2]])
    return {
        "nan vertex": ((nan, f), ValueError, "must be finite: 1 of 3"),
        "inf vertex": ((inf, f), ValueError, "must be finite"),
        "beyond float32": ((huge, f), ValueError, "within float32 range"),
        "index -1": ((TRI, [[0, 1, -1]]), ValueError, "indices in [0, 3)"),
        "index N": ((TRI, [[0, 1, 3]]), ValueError, "got indices in [0, 3]"),
        "faces (3,)": ((TRI, [0, 1, 2]), ValueError, "faces must have shape (M, 3)"),
        "faces (1, 4)": ((TRI, [[0, 1, 2, 0]]), ValueError, "faces must have shape (M, 3)"),
        "vertices (3,)": (([0.0, 1.0, 2.0], f), ValueError, "vertices must have shape (N, 3)"),
        "vertices (3, 2)": ((TRI[:, :2], f), ValueError, "vertices must have shape (N, 3)"),
        "no faces": ((TRI, np.zeros((0, 3), np.int64)), ValueError, "at least one triangle"),
        "empty": ((np.zeros((0, 3)), np.zeros((0, 3), np.int64)), ValueError, "at least one triangle"),
        "ragged vertices": (([[0, 0, 0], [1, 0]], f), ValueError, "rectangular array"),
        "float faces": ((TRI, [[0.0, 1.0, 2.0]]), TypeError, "faces must be an array of integer"),
        "bool faces": ((TRI, [[True, False, True]]), TypeError, "faces must be an array of integer"),
        "string vertices": ((TRI.astype(str), f), TypeError, "vertices must be an array of real numbers"),
        "complex vertices": ((TRI + 0j, f), TypeError, "vertices must be an array of real numbers"),
        "None vertices": ((None, f), TypeError, "vertices must be an array of real numbers"),
        "ranges not covering": ((TRI, [[0, 1, 2]] * 3, ((0, 2),)), ValueError, "must cover all 3 faces"),
        "ranges with a gap": ((TRI, [[0, 1, 2]] * 3, ((0, 1), (2, 1))), ValueError, "consecutive"),
        "empty range": ((TRI, [[0, 1, 2]], ((0, 0), (0, 1))), ValueError, "consecutive"),
        "range of strings": ((TRI, [[0, 1, 2]], (("0", "1"),)), TypeError, "integer pairs"),
        "ranges not a tuple": ((TRI, [[0, 1, 2]], 1), TypeError, "tuple of (first_face, face_count)"),
    }


@pytest.mark.parametrize("case", list(_soup_cases()))
def test_triangle_soup_rejects_what_it_cannot_draw(case):
    """Before the checks: NaN drew as background, -1 wrapped to 4294967295 and drew
    another triangle, faces (3,) failed inside wgpu, an empty soup raised from memoryview."""
    args, exc, needle = _soup_cases()[case]
    with pytest.raises(exc) as e:
        TriangleSoup(*args)
    assert type(e.value) is exc and needle in str(e.value), str(e.value)


def test_triangle_soup_stores_float64_and_uint32():
    s = TriangleSoup([[0, 0, 0], [2, 0, 0], [0, 3, 0], [0, 0, 4]], np.array([[0, 1, 2], [0, 2, 3]], np.int8), [(0, 2)])
    assert s.vertices.dtype == np.float64 and s.faces.dtype == np.uint32 and s.part_ranges == ((0, 2),)
    np.testing.assert_array_equal(s.faces, [[0, 1, 2], [0, 2, 3]])
    np.testing.assert_array_equal(s.bounds, [[0, 0, 0], [2, 3, 4]])
    assert to_soup(s) is s  # already checked: passed through


@pytest.mark.parametrize("bad", ["nan", "index"])
def test_to_soup_of_a_bad_trimesh_is_a_value_error(bad):
    v, f = TRI.copy(), np.array([[0, 1, 2]])
    if bad == "nan":
        v[0, 0] = np.nan
    else:
        f[0, 2] = 7
    with pytest.raises(ValueError, match="the mesh is not valid: TriangleSoup"):
        to_soup(trimesh.Trimesh(v, f, process=False))


# ---------------------------------------------------------------- mesh files


@pytest.mark.parametrize("ext", ["obj", "off", "stl", "glb", "ply"])
def test_garbage_mesh_file_names_the_file_and_the_format(tmp_path, ext):
    """Random bytes: trimesh sniffs a text encoding with an optional module
    (charset_normalizer) and reported its absence instead of the bad file."""
    path = tmp_path / f"garbage.{ext}"
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 300, dtype=np.uint8).tobytes())
    with pytest.raises(ValueError) as e:
        to_soup(str(path))
    msg = str(e.value)
    assert f"could not load mesh file {path}: not a valid {ext.upper()} file" in msg, msg
    assert "charset_normalizer" not in msg and "module" not in msg, msg


def test_garbled_stl_reports_the_mesh_not_the_camera(tmp_path):
    """A binary STL of random triangles holds NaN coordinates: the message names the
    file and the bad vertices (before, it surfaced later as a projection error)."""
    n = 20
    body = np.random.default_rng(1).integers(0, 256, 50 * n, dtype=np.uint8).tobytes()
    path = tmp_path / "garbled.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", n) + body)
    with pytest.raises(ValueError) as e:
        to_soup(path)
    assert f"mesh file {path}: TriangleSoup vertices must be finite" in str(e.value), str(e.value)


def test_mesh_path_that_is_a_folder_or_a_device(tmp_path):
    (tmp_path / "dir.obj").mkdir()
    with pytest.raises(ValueError, match=r"must be a regular file, but .*dir\.obj is a folder"):
        to_soup(tmp_path / "dir.obj")
    with pytest.raises(ValueError, match=r"must be a regular file, but /dev/null is not a regular file"):
        to_soup("/dev/null")
    with pytest.raises(ValueError, match="mesh file not found: /nonexistent/m.obj"):
        to_soup("/nonexistent/m.obj")


LOAD_MESH = """
import sys
from hbao_wgpu.scene import to_soup
try:
    to_soup(sys.argv[1])
except ValueError as e:
    print(e)
    sys.exit(3)
"""


def test_fifo_mesh_path_is_refused_not_waited_on(tmp_path):
    """trimesh.load opened a FIFO and waited for a writer forever."""
    fifo = tmp_path / "pipe.obj"
    os.mkfifo(fifo)
    r = run_isolated(LOAD_MESH, fifo, timeout=60)
    assert r.returncode == 3 and f"but {fifo} is not a regular file" in r.stdout, (r.stdout, r.stderr)


def test_fifo_mesh_through_the_cli_exits_2(tmp_path):
    fifo = tmp_path / "pipe.stl"
    os.mkfifo(fifo)
    code = "import sys; from hbao_wgpu.cli import main; sys.exit(main(['render', sys.argv[1], '--out', sys.argv[2]]))"
    r = run_isolated(code, fifo, tmp_path / "ao.png", timeout=60)
    assert r.returncode == 2 and "not a regular file" in r.stderr, (r.stdout, r.stderr)
    assert not (tmp_path / "ao.png").exists()


# ---------------------------------------------------------------- scene files

LOAD_SCENE = LOAD_MESH.replace("from hbao_wgpu.scene import to_soup", "from hbao_wgpu.scenefile import load_scene")
LOAD_SCENE = LOAD_SCENE.replace("to_soup(sys.argv[1])", "load_scene(sys.argv[1])")


def test_fifo_scene_file_is_refused_not_waited_on(tmp_path):
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    r = run_isolated(LOAD_SCENE, fifo)
    assert r.returncode == 3 and f"scene file must be a regular file, but {fifo}" in r.stdout, (r.stdout, r.stderr)


def test_scene_file_linked_to_dev_zero_is_refused(tmp_path):
    """tomllib read /dev/zero until memory ran out; in a subprocess with 4 GiB of
    address space so that a regression fails here instead of exhausting the machine."""
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    r = run_isolated(LOAD_SCENE, link)
    assert r.returncode == 3 and "not a regular file" in r.stdout, (r.stdout, r.stderr)


@pytest.mark.parametrize(
    "content, needle",
    [
        (b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested too deeply to parse"),
        ("resolution = [8, 8]\n# caf\u00e9\n".encode("latin-1"), "not a UTF-8 text file (byte 25"),
        (b"resolution = [8, 8\n", "not valid TOML"),
        (b"# " + b"x" * (1 << 20) + b"\n", "scene file too large (1048579 bytes); the limit is 1 MiB"),
    ],
    ids=["deep nesting", "latin-1", "bad TOML", "over 1 MiB"],
)
def test_unreadable_scene_files_are_errors_naming_the_file(tmp_path, content, needle):
    """Deep nesting ended in a RecursionError traceback, a non-UTF-8 file in a decode
    error without the file's name."""
    p = tmp_path / "bad.toml"
    p.write_bytes(content)
    with pytest.raises(ValueError) as e:
        load_scene(p)
    assert str(e.value).startswith("bad.toml: ") and needle in str(e.value), str(e.value)


def test_scene_file_that_is_a_folder(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(ValueError, match=r"scene file must be a regular file, but .*dir\.toml is a folder"):
        load_scene(tmp_path / "dir.toml")


# ---------------------------------------------------------------- scene graphs


def _nested_scene() -> trimesh.Scene:
    """Instances at three depths, rotated, scaled and moved, one geometry used twice,
    and a point cloud that neither flattening keeps."""
    tf = trimesh.transformations
    sc = trimesh.Scene()
    box, sph = trimesh.creation.box(extents=(1, 2, 3)), trimesh.creation.icosphere(1, 0.5)
    a = tf.translation_matrix((1, 0, 0)) @ tf.rotation_matrix(0.3, (0, 1, 0))
    b = tf.scale_matrix(0.5) @ tf.rotation_matrix(1.1, (1, 0, 1))
    sc.add_geometry(box, node_name="a", geom_name="box", transform=a)
    sc.add_geometry(sph, node_name="b", geom_name="sph", parent_node_name="a", transform=b)
    sc.add_geometry(
        box, node_name="c", geom_name="box", parent_node_name="b", transform=tf.translation_matrix((0, 3, 0))
    )
    sc.add_geometry(trimesh.PointCloud(np.ones((4, 3))), node_name="p", parent_node_name="a")
    sc.add_geometry(sph, node_name="d", geom_name="sph", transform=tf.rotation_matrix(2.0, (0, 0, 1)))
    return sc


def test_scene_parts_equal_scene_dump():
    sc = _nested_scene()
    ours = scene_parts(sc)
    ref = [g for g in sc.dump() if isinstance(g, trimesh.Trimesh)]
    assert [p.metadata["node"] for p in ours] == [g.metadata["node"] for g in ref] == ["a", "b", "c", "d"]
    for p, g in zip(ours, ref, strict=True):
        np.testing.assert_array_equal(p.faces, g.faces)
        # the same matrices multiplied in another association order: float64 rounding only
        np.testing.assert_allclose(p.vertices, g.vertices, rtol=0, atol=1e-12)


CHAIN_LOAD = """
import json, sys, time
from hbao_wgpu.scene import to_soup
t0 = time.perf_counter()
soup = to_soup(sys.argv[1])
seconds = time.perf_counter() - t0
print(json.dumps({"parts": len(soup.part_ranges), "last": soup.vertices[-8:].mean(0).tolist(), "s": seconds}))
"""


def test_deep_gltf_hierarchy_loads_fast(tmp_path):
    """A chain of 400 nested glTF nodes: Scene.dump() took 23 s at 200 nodes and had
    not finished after 100 s at 400 (its cost grows like depth^4); the linear walk
    takes well under a second."""
    n = 400
    tf = trimesh.transformations
    step = tf.translation_matrix((0.1, 0, 0)) @ tf.rotation_matrix(0.01, (0, 1, 0))
    sc, parent = trimesh.Scene(), None
    for i in range(n):
        box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
        sc.add_geometry(box, node_name=f"n{i}", geom_name=f"g{i}", parent_node_name=parent, transform=step)
        parent = f"n{i}"
    path = tmp_path / "chain.glb"
    sc.export(path)
    r = run_isolated(CHAIN_LOAD, path, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    # 400 linear steps take ~0.3 s on a shared 2-core machine; 5 s leaves room for a
    # slow runner while a depth^4 flattening needs minutes
    assert out["s"] < 5.0, f"flattening {n} nested nodes took {out['s']:.1f} s"
    assert out["parts"] == n
    # the last box (its 8 corners' mean) sits where the product of all 400 steps puts the origin
    expect = np.linalg.matrix_power(step, n)[:3, 3]
    np.testing.assert_allclose(out["last"], expect, atol=1e-4)  # float32 vertices of a ~10-unit scene
