"""Scene files (hbao_wgpu/scenefile.py): the shipped example renders through the CLI,
transforms and primitives are what they say, and every mistake names its key."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from hbao_wgpu.scenefile import load_scene, render_scene

from helpers import REPO

EXAMPLES = REPO / "examples"

MINIMAL = """
resolution = [40, 32]
[[mesh]]
primitive = "box"
size = [1.0, 1.0, 1.0]
[[camera]]
eye = [2.0, 2.0, 3.0]
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_example_scene_renders_through_cli(renderer, tmp_path, capsys):
    """`hbao-wgpu render examples/corner.toml`: one PNG per camera, some AO, the mesh
    behind both cameras culled."""
    import imageio.v3 as iio

    from hbao_wgpu.cli import main

    # copy so the PNGs land in tmp_path (outputs are relative to the scene file)
    shutil.copy(EXAMPLES / "corner.toml", tmp_path / "corner.toml")
    shutil.copy(EXAMPLES / "ring.obj", tmp_path / "ring.obj")
    assert main(["render", str(tmp_path / "corner.toml"), "--width", "999"]) == 2  # the file decides the size
    assert "cannot be used with a scene file" in capsys.readouterr().err
    assert not (tmp_path / "renders").exists()  # refused before anything was written
    assert main(["render", str(tmp_path / "corner.toml")]) == 0
    out = capsys.readouterr().out
    for cam in ("front", "low"):
        png = tmp_path / "renders" / f"corner_{cam}.png"
        img = iio.imread(png)
        assert img.shape == (360, 480), img.shape
        assert (img < 230).mean() > 0.02, f"{cam}: the corner scene must show occlusion"
    assert out.count("7/8 meshes drawn") == 2, out
    assert "bilateral_blur_x" in out  # the file's [settings] were used


def test_cli_flags_override_file_settings(renderer, tmp_path, capsys):
    from hbao_wgpu.cli import main

    p = write(tmp_path, MINIMAL + '[settings]\nblur = "bilateral"\n')
    assert main(["render", str(p), "--blur", "none", "--out", str(tmp_path / "o_{camera}.png")]) == 0
    out = capsys.readouterr().out
    assert "passes: gbuffer, hbao_tiles, hbao)" in out, out
    assert (tmp_path / "o_camera1.png").exists()


def test_primitives_and_transforms(tmp_path):
    text = """
[[mesh]]
primitive = "box"
size = [2.0, 1.0, 4.0]
scale = 0.5
rotate_deg = [0.0, 90.0, 0.0]
translate = [10.0, 0.0, 0.0]
[[mesh]]
primitive = "cylinder"
radius = 0.5
height = 3.0
[[mesh]]
primitive = "plane"
size = [2.0, 6.0]
translate = [0.0, -1.0, 0.0]
[[mesh]]
primitive = "sphere"
radius = 2.0
[[camera]]
name = "a"
eye = [0, 0, 9]
[[camera]]
name = "b"
eye = [9, 0, 0]
resolution = [16, 8]
"""
    s = load_scene(write(tmp_path, text))
    box, cyl, plane, sph = s.meshes
    # scale 0.5 then 90 deg about y swaps x and z extents: (1, .5, 2) -> (2, .5, 1), moved to x = 10
    np.testing.assert_allclose(box.bounds, [[9, -0.25, -0.5], [11, 0.25, 0.5]], atol=1e-9)
    np.testing.assert_allclose(cyl.bounds[:, 1], [-1.5, 1.5], atol=1e-9)  # cylinder axis is y
    np.testing.assert_allclose(plane.bounds, [[-1, -1, -3], [1, -1, 3]], atol=1e-9)
    assert np.allclose(plane.face_normals, [0, 1, 0])  # the plane faces +y
    np.testing.assert_allclose(np.linalg.norm(sph.vertices, axis=1), 2.0, atol=1e-9)
    assert [n for n, _ in s.cameras] == ["a", "b"]
    assert (s.cameras[0][1].width, s.cameras[1][1].width, s.cameras[1][1].height) == (512, 16, 8)
    assert [os.path.basename(o) for o in s.outputs] == ["s_a.png", "s_b.png"]


def test_mesh_file_relative_to_scene_file(renderer, tmp_path):
    import trimesh

    sub = tmp_path / "models"
    sub.mkdir()
    trimesh.creation.box(extents=(1, 2, 3)).export(sub / "b.ply")
    scene_dir = tmp_path / "scenes"
    scene_dir.mkdir()
    p = write(
        scene_dir,
        MINIMAL.replace(
            'primitive = "box"\nsize = [1.0, 1.0, 1.0]', 'file = "../models/b.ply"\ntranslate = [0.0, 1.0, 0.0]'
        ),
    )
    s = load_scene(p)
    np.testing.assert_allclose(s.meshes[0].bounds, [[-0.5, 0, -1.5], [0.5, 2, 1.5]], atol=1e-6)
    ((name, png, res),) = render_scene(s, renderer)
    assert os.path.exists(png) and res.ao.shape == (32, 40) and res.draws == 1


BAD = [
    ("colour = 1\n", "(top level).colour: unknown key; allowed: resolution, output, settings, mesh, camera"),
    ("[settings]\nradius = -1.0\n", "[settings]: settings.radius must be in"),
    ("[settings]\nblurr = 'none'\n", "[settings].blurr: unknown key; allowed: directions"),
    ("[settings]\nblur = 'box'\n", "[settings]: settings.blur must be one of ['none', 'gaussian'"),
    ("resolution = [10]\n", "resolution must be [width, height]"),
    ("output = 'x.jpg'\n", "output must be a path ending in .png"),
    ("[[mesh]]\nprimitive = 'cone'\n", "[[mesh]] #2.primitive must be one of box, sphere, cylinder, plane"),
    (
        "[[mesh]]\nprimitive = 'box'\nsizes = [1, 1, 1]\n",
        "[[mesh]] #2.sizes: unknown key; allowed: primitive, size, translate",
    ),
    ("[[mesh]]\nprimitive = 'box'\nsize = [1, -1, 1]\n", "[[mesh]] #2.size must be a list of 3 finite numbers > 0"),
    ("[[mesh]]\nprimitive = 'sphere'\nsubdivisions = 9\n", "[[mesh]] #2.subdivisions must be an integer in [0, 6]"),
    ("[[mesh]]\nfile = 'nope.obj'\n", "[[mesh]] #2.file: mesh file not found"),
    ("[[mesh]]\nfile = 'a.obj'\nprimitive = 'box'\n", "[[mesh]] #2: give exactly one of 'file'"),
    (
        "[[mesh]]\nprimitive = 'box'\nrotate_deg = [0, 'x', 0]\n",
        "[[mesh]] #2.rotate_deg must be a list of 3 finite numbers",
    ),
    ("[[mesh]]\nprimitive = 'box'\nscale = 0\n", "[[mesh]] #2.scale must be a finite number > 0"),
    ("[[camera]]\nname = 'camera1'\neye = [1, 1, 1]\n", "camera names must be unique"),
    ("[[camera]]\ntarget = [1, 1, 1]\n", "[[camera]] #2.eye is required"),
    ("[[camera]]\neye = [1, 1, 1]\nfov = 40\n", "[[camera]] #2.fov: unknown key; allowed: name, eye, target"),
    ("[[camera]]\neye = [1, 1, 1]\nfar = 0.01\n", "[[camera]] #2 (camera2): camera far must be at least"),
    ("[[camera]]\neye = [1, 1, 1]\nresolution = [0, 5]\n", "[[camera]] #2.resolution must be [width, height]"),
    ("resolution = [8, 8\n", "not valid TOML"),
    # projections: one a camera; each key of the intrinsics / ortho table named
    (
        "[[camera]]\neye = [1, 1, 1]\northo = {half_height = 1}\nfov_y_deg = 40\n",
        "[[camera]] #2 (camera2): fov_y_deg and ortho exclude each other",
    ),
    (
        "[[camera]]\neye = [1, 1, 1]\northo = {half_height = 1}\nintrinsics = {fx = 9, fy = 9, cx = 4, cy = 4}\n",
        "[[camera]] #2 (camera2): intrinsics and ortho exclude each other",
    ),
    ("[[camera]]\neye = [1, 1, 1]\nintrinsics = {fx = 30, fy = 30, cx = 19.5}\n", "(camera2).intrinsics needs cy"),
    (
        "[[camera]]\neye = [1, 1, 1]\nintrinsics = {fx = 30, fy = 30, cx = 19.5, cy = 15, k1 = 0.1}\n",
        "[[camera]] #2 (camera2).intrinsics.k1: unknown key; allowed: fx, fy, cx, cy, convention",
    ),
    (
        "[[camera]]\neye = [1, 1, 1]\nintrinsics = {fx = 30, fy = 30, cx = 19.5, cy = 15, convention = 'dx'}\n",
        "(camera2).intrinsics.convention must be one of ['opencv', 'opengl'], got 'dx'",
    ),
    (
        "[[camera]]\neye = [1, 1, 1]\nintrinsics = {fx = '30', fy = 30, cx = 19.5, cy = 15}\n",
        "(camera2).intrinsics.fx must be a number, got '30' (str)",
    ),
    (
        "[[camera]]\neye = [1, 1, 1]\nintrinsics = {fx = 1e9, fy = 30, cx = 19.5, cy = 15}\n",
        "[[camera]] #2 (camera2): camera intrinsics fx must be in [0.1745, 2.292e+06] pixels for a 40-pixel side",
    ),
    ("[[camera]]\neye = [1, 1, 1]\nintrinsics = [30, 30, 19.5, 15]\n", "(camera2).intrinsics must be a table of fx"),
    ("[[camera]]\neye = [1, 1, 1]\northo = {}\n", "(camera2).ortho needs half_width or half_height"),
    (
        "[[camera]]\neye = [1, 1, 1]\northo = {half_height = -1}\n",
        "(camera2).ortho.half_height must be in [1e-15, 1e+15] world units, got -1.0",
    ),
    ("[[camera]]\neye = [1, 1, 1]\northo = {depth = 1}\n", "(camera2).ortho.depth: unknown key; allowed: half_width"),
]


@pytest.mark.parametrize("extra, needle", BAD, ids=[n.split(":")[0][:40] for _, n in BAD])
def test_bad_scene_files_name_the_key(tmp_path, extra, needle):
    top, rest = (extra, "") if not extra.startswith("[") else ("", extra)
    base = MINIMAL.replace("resolution = [40, 32]\n", "") if extra.startswith("resolution") else MINIMAL
    p = write(tmp_path, top + base + rest)
    with pytest.raises(ValueError) as e:
        load_scene(p)
    assert needle in str(e.value), str(e.value)
    assert str(e.value).startswith("s.toml: "), str(e.value)


def test_missing_tables(tmp_path):
    with pytest.raises(ValueError, match=r"at least one \[\[mesh\]\]"):
        load_scene(write(tmp_path, "[[camera]]\neye = [1, 1, 1]\n"))
    with pytest.raises(ValueError, match=r"at least one \[\[camera\]\]"):
        load_scene(write(tmp_path, "[[mesh]]\nprimitive = 'box'\n"))


def test_cli_bad_scene_file_is_a_clear_error(tmp_path, capsys):
    from hbao_wgpu.cli import main

    p = write(tmp_path, MINIMAL + "[settings]\nsteps = 0\n")
    assert main(["render", str(p)]) == 2
    err = capsys.readouterr().err
    assert "[settings]" in err and "steps" in err, err


# ---------------------------------------------------------------- scene files from someone else


def _outside_link(tmp_path):
    """scenes/s.toml beside scenes/out -> ../elsewhere (a symlink out of the folder)."""
    scenes, elsewhere = tmp_path / "scenes", tmp_path / "elsewhere"
    scenes.mkdir()
    elsewhere.mkdir()
    (scenes / "out").symlink_to(elsewhere, target_is_directory=True)
    return scenes


@pytest.mark.parametrize(
    "output, needle",
    [
        ("{abs}/x.png", "must be a relative path inside"),
        ("../x.png", "must stay inside"),
        ("renders/../../x.png", "must stay inside"),
        ("out/x.png", "must stay inside"),  # out is a symlink to ../elsewhere
        ("out/{camera}.png", "must stay inside"),
    ],
)
def test_outputs_stay_in_the_scene_folder(tmp_path, output, needle):
    """A scene file could write anywhere: an absolute output, ../, or a folder that is a
    symlink out of the scene's folder."""
    scenes = _outside_link(tmp_path)
    p = write(scenes, f"output = '{output.replace('{abs}', str(tmp_path))}'\n" + MINIMAL)
    with pytest.raises(ValueError) as e:
        load_scene(p)
    assert str(e.value).startswith("s.toml: output") and needle in str(e.value), str(e.value)


def test_outputs_inside_the_scene_folder_are_allowed(tmp_path):
    scenes = _outside_link(tmp_path)
    (scenes / "renders").mkdir()
    s = load_scene(write(scenes, "output = 'renders/../renders/{camera}.png'\n" + MINIMAL))
    assert s.outputs == [str(scenes / "renders" / "camera1.png")]


@pytest.mark.parametrize("name", ["..", ".", "a/b", "a\\b", "", "{camera}", " x", "-x", ".hidden", "x" * 65, 5])
def test_camera_names_are_safe_file_names(tmp_path, name):
    """A camera named '..' passed the old check, and '{camera}/x.png' then wrote ../x.png."""
    text = "output = '{camera}/x.png'\n" + MINIMAL.replace("[[camera]]\n", "[[camera]]\nname = " + _toml(name) + "\n")
    with pytest.raises(ValueError) as e:
        load_scene(write(tmp_path, text))
    assert "[[camera]] #1.name must be 1-64 letters, digits" in str(e.value), str(e.value)
    assert not (tmp_path.parent / "x.png").exists()


def _toml(v):
    return str(v) if isinstance(v, int) else '"' + v.replace("\\", "\\\\") + '"'


def test_good_camera_names(tmp_path):
    text = MINIMAL + "[[camera]]\nname = 'Front_2.v-1'\neye = [1, 2, 3]\n"
    s = load_scene(write(tmp_path, "output = '{camera}/x.png'\n" + text))
    assert [os.path.relpath(o, tmp_path) for o in s.outputs] == ["camera1/x.png", "Front_2.v-1/x.png"]


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
@pytest.mark.parametrize("target", ["s.toml", "b.ply"])
def test_outputs_never_overwrite_the_scene_or_its_meshes(tmp_path, link, target):
    """An output that is (a link to) the scene file or one of its meshes is refused."""
    import trimesh

    trimesh.creation.box().export(tmp_path / "b.ply")
    p = write(
        tmp_path, "output = 'o.png'\n" + MINIMAL.replace('primitive = "box"\nsize = [1.0, 1.0, 1.0]', 'file = "b.ply"')
    )
    before = (tmp_path / target).read_bytes()
    (os.symlink if link == "symlink" else os.link)(tmp_path / target, tmp_path / "o.png")
    with pytest.raises(ValueError) as e:
        load_scene(p)
    what = "scene file" if target == "s.toml" else "mesh file"
    assert f"is the {what} being read" in str(e.value), str(e.value)
    assert (tmp_path / target).read_bytes() == before


# ---------------------------------------------------------------- the radius rule

PLATE_SCENE = """
resolution = [32, 32]
[[mesh]]
primitive = "plane"
size = [20.0, 20.0]
[[mesh]]
primitive = "box"
size = [0.2, 0.4, 0.2]
translate = [0.0, 0.2, 0.0]
[[camera]]
eye = [0.5, 0.5, 0.8]
target = [0.0, 0.2, 0.0]
"""


@pytest.mark.parametrize(
    "table, unit, radius",
    [
        ("", "scene", 0.5),  # no radius: SCENE_RADIUS_FRACTION of the framed box
        ("radius = 0.05\n", "view", 0.05),  # a radius alone: view units, as before
        ("radius = 0.2\nradius_unit = 'scene'\n", "scene", 0.2),
        ("radius_unit = 'view'\n", "view", 0.5),  # Settings' default radius
    ],
)
def test_scene_file_radius_rule(renderer, tmp_path, table, unit, radius):
    """[settings] follows the CLI's rule (docs/scenefile.md, "Radius"), and a 'scene'
    radius is a fraction of the framed box: the box on the plate, not the 20 x 20 plate."""
    from hbao_wgpu.framing import SCENE_RADIUS_FRACTION

    assert SCENE_RADIUS_FRACTION == 0.5  # the first case's radius
    scene = load_scene(write(tmp_path, PLATE_SCENE + "[settings]\n" + table))
    assert (scene.settings.radius_unit, scene.settings.radius) == (unit, radius)
    ((_, _, res),) = render_scene(scene, renderer, write=False)
    box_radius = float(np.linalg.norm([0.2, 0.4, 0.2]) / 2)
    expect = radius * box_radius if unit == "scene" else radius
    assert np.isclose(res.radius, expect, rtol=1e-12), (res.radius, expect)


def test_documented_example_loads(tmp_path):
    """The TOML example of docs/scenefile.md is a valid scene file, and its cameras have
    the projections it says (a fov, intrinsics, an orthographic view)."""
    import re

    block = re.search(r"```toml\n(.*?)```", (REPO / "docs" / "scenefile.md").read_text(), re.S).group(1)
    shutil.copy(EXAMPLES / "ring.obj", tmp_path / "ring.obj")
    cams = dict(load_scene(write(tmp_path, block, "corner.toml")).cameras)
    assert cams["front"].intrinsics is None and cams["front"].fov_y_deg == 50.0
    assert cams["calibrated"].intrinsics == (420.0, 418.5, 241.3, 176.9)
    assert cams["plan"].kind == "orthographic" and cams["plan"].ortho == (2.0 * 480 / 360, 2.0)
