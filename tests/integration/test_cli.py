"""The command line (hbao_wgpu/cli.py) `render`: the demo, flags, clear errors with
exit status 2, and outputs that never overwrite an input or each other."""

from __future__ import annotations

import errno
import os
import re
import struct

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.cli import main
from hbao_wgpu.gpu.renderer import resolve_reads


def test_cli_renders_demo(renderer, tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "ao.png"
    assert (
        main(["render", "--out", str(out), "--npy", str(tmp_path / "ao.npy"), "--width", "64", "--height", "48"]) == 0
    )
    img = iio.imread(out)
    assert img.shape == (48, 64) and img.min() < 200 and img.max() == 255
    ao = np.load(tmp_path / "ao.npy")
    assert ao.dtype == np.float32
    np.testing.assert_array_equal(img, np.round(np.clip(ao, 0, 1) * 255).astype(np.uint8))  # one render, two files
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"wrote {out} (64x48, built-in demo scene)"
    assert lines[1].startswith("AO radius: 0.5 view units (")  # the demo keeps its radius in view units
    assert lines[2] == f"wrote {tmp_path / 'ao.npy'}" and lines[3].startswith("adapter: ")
    auto = resolve_reads("auto", renderer.adapter_info)  # the CLI's Renderer(reads='auto') as chosen
    assert lines[3].endswith(f", {auto} texture reads)"), lines[3]
    # A GPU time line only where the adapter has timestamps, naming the passes that ran.
    gpu = [line for line in lines if line.startswith("GPU time: ")]
    assert len(gpu) == int(renderer.has_timestamps)
    assert all(re.match(r"GPU time: gbuffer \d+\.\d\d ms, hbao \d+\.\d\d ms", g) for g in gpu), gpu
    assert re.fullmatch(r"wall time: \d+\.\d ms; passes: gbuffer, hbao_tiles, hbao(, \w+)*", lines[-1]), lines


def test_cli_bad_setting_is_a_clear_error(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path / "x.png"), "--directions", "6"]) == 2
    assert "multiple of 4" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_cli_camera_flags_apply_to_the_demo(renderer, tmp_path):
    size = ["--width", "32", "--height", "32"]
    assert main(["render", "--out", str(tmp_path / "a.png"), "--npy", str(tmp_path / "a.npy"), *size]) == 0
    # "=": a leading minus would read as a flag
    other = ["--eye=-2,2,3", "--fov", "40"]
    assert main(["render", "--out", str(tmp_path / "b.png"), "--npy", str(tmp_path / "b.npy"), *size, *other]) == 0
    assert not np.array_equal(np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy"))


def test_cli_unwritable_output_is_a_clear_error(adapter, tmp_path, capsys):
    """The error names the output that could not be written, not only the folder
    that makedirs tripped over."""
    (tmp_path / "file").write_text("x")
    assert main(["render", "--out", str(tmp_path / "file" / "ao.png"), "--width", "8", "--height", "8"]) == 2
    err = capsys.readouterr().err
    assert f"hbao-wgpu: error: [Errno {errno.EEXIST}] could not write {tmp_path / 'file' / 'ao.png'}: " in err, err
    assert (tmp_path / "file").read_text() == "x"


def test_cli_orbit_camera_frames_the_mesh_bounds(renderer, tmp_path):
    """A mesh is shown by Camera.around_bounds (2.5 bounding radii, the azimuth and
    elevation flags) with a radius of SCENE_RADIUS_FRACTION bounding radii: the CLI's
    image is the render through that camera with that radius (two boxes meeting at a
    crease, so the radius shows)."""
    from hbao_wgpu.framing import SCENE_RADIUS_FRACTION

    mesh = tmp_path / "boxes.ply"
    trimesh.util.concatenate(
        [
            trimesh.creation.box(extents=(1, 2, 3)),
            trimesh.creation.box(extents=(2, 0.5, 2)).apply_translation((1, -1, 0)),
        ]
    ).export(mesh)
    flags = ["--width", "24", "--height", "16", "--azimuth", "60", "--elevation", "10"]
    assert main(["render", str(mesh), "--out", str(tmp_path / "a.png"), "--npy", str(tmp_path / "a.npy"), *flags]) == 0
    soup = hb.to_soup(str(mesh))
    cam = hb.Camera.around_bounds(soup.bounds, 60, 10, distance=2.5, width=24, height=16)
    settings = hb.Settings(radius=SCENE_RADIUS_FRACTION, radius_unit="scene")
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), renderer.render(soup, cam, settings).ao)
    assert not np.array_equal(np.load(tmp_path / "a.npy"), renderer.render(soup, cam).ao)  # 0.5 view units differ


# ---------------------------------------------------------------- --shade


def _lit_sphere(renderer):
    """AO and G-buffer of a sphere on a floor, seen from the front and above."""
    sphere = trimesh.creation.icosphere(3, radius=0.5)
    sphere.apply_translation((0, 0.5, 0))
    floor = trimesh.creation.box(extents=(3, 0.1, 3))
    floor.apply_translation((0, -0.05, 0))
    cam = hb.Camera(eye=(0, 1.2, 2.5), target=(0, 0.4, 0), width=48, height=48)
    res = renderer.render([sphere, floor], cam, intermediates=True)
    return res.ao, res.gbuffer


def test_shade_lights_what_faces_the_light(renderer):
    """Lambert x AO: sphere pixels facing the light (n . L > 0.8) are brighter than
    those facing away (n . L < 0); background stays BACKGROUND; values in [0, 1]."""
    from hbao_wgpu.shade import BACKGROUND, LIGHT, shade

    ao, g = _lit_sphere(renderer)
    img = shade(ao, g)
    fg = np.sum(g[..., :3] ** 2, -1) > 0
    ndl = g[..., :3] @ LIGHT
    assert img.shape == ao.shape and img.dtype == np.float32 and 0 <= img.min() and img.max() <= 1
    assert np.all(img[~fg] == BACKGROUND) and (~fg).any()
    toward, away = fg & (ndl > 0.8), fg & (ndl < 0.0)
    assert toward.any() and away.any()
    assert img[toward].mean() > img[away].mean() + 0.3
    assert np.all(img[fg] <= ao[fg] + 1e-6)  # the light only darkens AO (1 = fully lit, open)


def test_shade_refuses_mismatched_inputs():
    from hbao_wgpu.shade import shade

    with pytest.raises(ValueError, match=r"ao \(H, W\) and a gbuffer \(H, W, 4\)"):
        shade(np.ones((4, 4)), np.zeros((4, 5, 4)))


def test_cli_shade_writes_the_lit_png(renderer, tmp_path):
    """`render mesh --shade`: the PNG is shade(AO, G-buffer); --npy still holds the AO."""
    import imageio.v3 as iio

    from hbao_wgpu.shade import shade

    mesh = tmp_path / "ring.obj"
    trimesh.creation.annulus(0.2, 0.4, 0.2, sections=16).export(mesh)
    out = ["--out", str(tmp_path / "s.png"), "--npy", str(tmp_path / "s.npy"), "--npy-gbuffer", str(tmp_path / "g.npy")]
    assert main(["render", str(mesh), "--shade", *out, "--width", "32", "--height", "32"]) == 0
    img = iio.imread(tmp_path / "s.png")
    ao, g = np.load(tmp_path / "s.npy"), np.load(tmp_path / "g.npy")
    assert img.shape == (32, 32) and img.dtype == np.uint8
    np.testing.assert_array_equal(img, np.round(shade(ao, g) * 255).astype(np.uint8))
    assert img.min() < np.round(ao.min() * 255)  # darker than the AO alone: the light is in it


def test_shade_with_a_scene_file_is_refused(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[[mesh]]\nprimitive = "box"\n[[camera]]\neye = [2, 2, 2]\n')
    assert main(["render", str(tmp_path / "s.toml"), "--shade"]) == 2
    assert "--shade cannot be used with a scene file" in capsys.readouterr().err


# ---------------------------------------------------------------- outputs and inputs


def _links(tmp_path):
    """ring.obj, and links to it with output extensions."""
    mesh = tmp_path / "ring.obj"
    trimesh.creation.annulus(0.2, 0.4, 0.2, sections=8).export(mesh)
    os.symlink(mesh, tmp_path / "sym.png")
    os.symlink(mesh, tmp_path / "sym.npy")
    os.link(mesh, tmp_path / "hard.png")
    return mesh


OVERWRITES = {
    "--out the mesh": (["--out", "ring.obj"], "--out must be a path ending in .png"),
    "--npy the mesh": (["--npy", "ring.obj"], "--npy must be a path ending in .npy"),
    "--npy-gbuffer the mesh": (["--npy-gbuffer", "ring.obj"], "--npy-gbuffer must be a path ending in .npy"),
    "--npy a png": (["--npy", "x.png"], "--npy must be a path ending in .npy"),
    "--out a symlink to the mesh": (["--out", "sym.png"], "is the input mesh being read"),
    "--out a hard link to the mesh": (["--out", "hard.png"], "is the input mesh being read"),
    "--npy a symlink to the mesh": (["--npy", "sym.npy"], "is the input mesh being read"),
    "--npy and --npy-gbuffer alike": (
        ["--npy", "a.npy", "--npy-gbuffer", "./a.npy"],
        "--npy-gbuffer and --npy are the same file",
    ),
}


@pytest.mark.parametrize("case", list(OVERWRITES))
def test_outputs_never_overwrite_inputs(tmp_path, capsys, monkeypatch, case):
    """`render ring.obj --out ring.obj` turned the mesh into a PNG (exit 0); so did
    --npy, and links to the mesh.  Refused before any rendering, exit status 2."""
    import hbao_wgpu.gpu

    mesh = _links(tmp_path)
    before = mesh.read_bytes()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(hbao_wgpu.gpu, "default_renderer", lambda: pytest.fail("rendering began"))
    argv, needle = OVERWRITES[case]
    files_before = sorted(os.listdir(tmp_path))
    assert main(["render", "ring.obj", *argv, "--width", "8", "--height", "8"]) == 2
    assert needle in capsys.readouterr().err
    assert mesh.read_bytes() == before and sorted(os.listdir(tmp_path)) == files_before


@pytest.mark.parametrize("out", ["s.toml", "sym.png", "hard.png", "{camera}.toml"])
def test_scene_file_out_never_overwrites_its_inputs(tmp_path, capsys, monkeypatch, out):
    """With a scene file, --out could overwrite the scene file or one of its meshes."""
    import hbao_wgpu.gpu

    mesh = _links(tmp_path)
    (tmp_path / "s.toml").write_text('[[mesh]]\nfile = "ring.obj"\n[[camera]]\nname = "sym"\neye = [1, 1, 1]\n')
    before = {p: (tmp_path / p).read_bytes() for p in ("s.toml", "ring.obj")}
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(hbao_wgpu.gpu, "default_renderer", lambda: pytest.fail("rendering began"))
    assert main(["render", "s.toml", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--out must be a path ending in .png" in err or "is the mesh file being read" in err, err
    assert before == {p: (tmp_path / p).read_bytes() for p in ("s.toml", "ring.obj")}
    assert mesh.exists()


def test_garbage_mesh_through_the_cli_names_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.obj"
    bad.write_bytes(bytes(range(256)) * 4)
    assert main(["render", str(bad), "--out", str(tmp_path / "ao.png")]) == 2
    err = capsys.readouterr().err
    assert f"could not load mesh file {bad}: not a valid OBJ file" in err and "charset" not in err, err
    assert not (tmp_path / "ao.png").exists()


def test_mesh_no_camera_can_frame_is_a_mesh_error(tmp_path, capsys, monkeypatch):
    """A garbled binary STL with finite coordinates up to ~1e37: the message was the
    orbit camera's ("camera near must be in ..."), not the mesh's."""
    import hbao_wgpu.gpu

    rng = np.random.default_rng(2)
    tri = np.zeros(20, dtype=[("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    tri["v"] = rng.standard_normal((20, 3, 3)) * 10.0 ** rng.integers(-30, 38, (20, 3, 3))
    stl = tmp_path / "odd.stl"
    stl.write_bytes(b"\0" * 80 + struct.pack("<I", 20) + tri.tobytes())
    monkeypatch.setattr(hbao_wgpu.gpu, "default_renderer", lambda: pytest.fail("rendering began"))
    assert main(["render", str(stl), "--out", str(tmp_path / "ao.png"), "--width", "8", "--height", "8"]) == 2
    err = capsys.readouterr().err
    assert f"mesh {stl}: no camera can frame its bounding box" in err and "garbled" in err, err
