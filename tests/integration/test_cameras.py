"""Projections outside the library: the CLI's --intrinsics / --ortho, a scene file's
[[camera]] intrinsics / ortho tables and a batch camera list's "intrinsics" / "ortho"
each render what the library renders through the equivalent Camera, bit for bit
(same device, same shaders, same inputs), and the batch's manifest records it."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu import Camera, Settings
from hbao_wgpu.batch import INDEX, MANIFEST, read_manifest, run_batch
from hbao_wgpu.camera_input import ORBIT_ORTHO_MARGIN
from hbao_wgpu.cli import main
from hbao_wgpu.framing import SCENE_RADIUS_FRACTION, bounding_radius, frame_bounds
from hbao_wgpu.scenefile import load_scene, render_scene

W, H = 48, 32  # not square: the aspect decides an orthographic half width


@pytest.fixture(scope="module")
def boxes(tmp_path_factory):
    """Two boxes meeting at a crease (AO shows), as a mesh file."""
    path = tmp_path_factory.mktemp("mesh") / "boxes.ply"
    trimesh.util.concatenate(
        [
            trimesh.creation.box(extents=(1, 2, 3)),
            trimesh.creation.box(extents=(2, 0.5, 2)).apply_translation((1, -1, 0)),
        ]
    ).export(path)
    return path


def _exit_code(argv) -> int:
    """main's status, argparse's refusals (SystemExit) included."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code)


# ---------------------------------------------------------------- CLI
DEMO = {"eye": (2.6, 2.2, 3.0), "target": (-0.3, 0.4, -0.6), "near": 0.1, "far": 20.0}  # hb.demo_camera's pose
CLI_CASES = {
    "ortho": (["--ortho", "1.7"], {"ortho": (1.7 * W / H, 1.7)}),
    "opencv": (["--intrinsics", "40,36,20.5,17"], {"intrinsics": (40.0, 36.0, 20.5, 17.0)}),
    # OpenGL window coordinates from the bottom left, pixel centres at half-integers
    "opengl": (["--intrinsics", "40,36,21,15", "--convention", "opengl"], {"intrinsics": (40.0, 36.0, 20.5, 16.5)}),
}


@pytest.mark.parametrize("mesh", [False, True], ids=["demo", "orbit"])
@pytest.mark.parametrize("case", list(CLI_CASES))
def test_cli_projections_match_the_library(renderer, tmp_path, boxes, capsys, mesh, case):
    """`render [MESH] --ortho/--intrinsics`: the demo camera and the auto-framed orbit
    camera keep their pose and take the projection; the AO is the library's through
    that Camera, and differs from the fov camera's (the flag is not ignored)."""
    flags, proj = CLI_CASES[case]
    npy = tmp_path / "ao.npy"
    argv = ["render", *([str(boxes)] if mesh else []), "--out", str(tmp_path / "ao.png"), "--npy", str(npy)]
    assert main([*argv, "--width", str(W), "--height", str(H), *flags]) == 0
    kind = "orthographic" if case == "ortho" else "intrinsics"
    assert f"{W}x{H}, {boxes if mesh else 'built-in demo scene'}, {kind})" in capsys.readouterr().out
    if mesh:
        scene = hb.to_soup(str(boxes))
        settings = Settings(radius=SCENE_RADIUS_FRACTION, radius_unit="scene")
        cam = Camera.around_bounds(scene.bounds, 35.0, 25.0, distance=2.5, width=W, height=H, **proj)
        fov = Camera.around_bounds(scene.bounds, 35.0, 25.0, distance=2.5, width=W, height=H)
    else:
        scene, settings = hb.demo_scene(), Settings()
        cam, fov = Camera(**DEMO, width=W, height=H, **proj), hb.demo_camera(W, H)
    assert cam.kind == ("orthographic" if case == "ortho" else "perspective")
    ao = np.load(npy)
    np.testing.assert_array_equal(ao, renderer.render(scene, cam, settings).ao)
    assert not np.array_equal(ao, renderer.render(scene, fov, settings).ao)


BAD_CLI = [
    (["--ortho", "1", "--fov", "40"], "not allowed with argument"),
    (["--intrinsics", "40,40,20,20", "--ortho", "1"], "not allowed with argument"),
    (["--intrinsics", "40,40,20"], "expected four comma-separated numbers FX,FY,CX,CY"),
    (["--intrinsics", "a,b,c,d"], "expected comma-separated numbers"),
    (["--intrinsics", "nan,40,20,20"], "camera intrinsics fx must be a finite number"),
    (["--intrinsics", "1e9,40,20,20"], "camera intrinsics fx must be in"),
    (["--intrinsics", "40,40,1e6,20"], "puts the principal point more than 100 image sizes"),
    (["--intrinsics", "40,40,20,20", "--convention", "vulkan"], "invalid choice: 'vulkan'"),
    (["--convention", "opengl"], "--convention applies to --intrinsics"),
    (["--ortho", "0"], "--ortho HALF_HEIGHT must be in [1e-15, 1e+15] world units, got 0.0"),
    (["--ortho", "-1"], "--ortho HALF_HEIGHT must be in"),
]


@pytest.mark.parametrize("flags, needle", BAD_CLI, ids=[" ".join(f) for f, _ in BAD_CLI])
def test_cli_bad_projections_exit_2(tmp_path, capsys, flags, needle):
    """A bad or conflicting projection flag: exit status 2 with the message, nothing written."""
    out = tmp_path / "ao.png"
    assert _exit_code(["render", "--out", str(out), "--width", "8", "--height", "8", *flags]) == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert not out.exists()


def test_cli_projection_flags_with_a_scene_file_are_refused(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text("[[mesh]]\nprimitive = 'box'\n[[camera]]\neye = [2, 2, 3]\n")
    for flags in (["--ortho", "1"], ["--intrinsics", "40,40,20,20"]):
        assert main(["render", str(p), *flags]) == 2
        assert f"{flags[0]} cannot be used with a scene file" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.png"))


# ---------------------------------------------------------------- scene files
SCENE = """
resolution = [48, 32]
[settings]
radius = 0.4
[[mesh]]
primitive = "box"
size = [4.0, 0.1, 4.0]
translate = [0.0, -0.05, 0.0]
[[mesh]]
primitive = "box"
size = [0.8, 0.8, 0.8]
translate = [0.0, 0.4, 0.0]
[[camera]]
name = "cv"
eye = [2.0, 1.6, 2.4]
intrinsics = {fx = 44.0, fy = 40.0, cx = 26.5, cy = 14.0}
[[camera]]
name = "gl"
eye = [2.0, 1.6, 2.4]
far = 20.0
intrinsics = {fx = 44.0, fy = 40.0, cx = 24.0, cy = 16.0, convention = "opengl"}
[[camera]]
name = "iso"
eye = [1.5, 2.5, 2.0]
resolution = [32, 40]
ortho = {half_width = 1.5}
"""


def test_scene_file_projections_match_the_library(renderer, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENE)
    scene = load_scene(p)
    pose = {"eye": (2.0, 1.6, 2.4), "target": (0.0, 0.0, 0.0)}
    expected = {
        "cv": Camera.from_intrinsics(44.0, 40.0, 26.5, 14.0, 48, 32, **pose),
        "gl": Camera.from_intrinsics(44.0, 40.0, 24.0, 16.0, 48, 32, **pose, far=20.0, convention="opengl"),
        "iso": Camera.orthographic(1.5, eye=(1.5, 2.5, 2.0), width=32, height=40),
    }
    assert dict(scene.cameras) == expected
    assert expected["iso"].ortho == (1.5, 1.5 * 40 / 32) and expected["gl"].intrinsics == (44.0, 40.0, 23.5, 15.5)
    for name, _, res in render_scene(scene, renderer, write=False):
        np.testing.assert_array_equal(res.ao, renderer.render(scene.meshes, expected[name], Settings(radius=0.4)).ao)
        assert (res.ao < 0.9).any(), f"{name}: the crease must show AO"


# ---------------------------------------------------------------- batch camera lists
def _batch_cameras(fb):
    """(camera list entries, the Camera each must resolve to for a mesh with framed box fb)."""
    eye = {"eye": [3.0, 2.0, 4.0], "target": [0.5, -0.5, 0.0]}
    hh = ORBIT_ORTHO_MARGIN * bounding_radius(fb)
    orbit = dict(distance=2.5, width=W, height=H)
    return [
        (
            {**eye, "intrinsics": {"fx": 50, "fy": 46, "cx": 25, "cy": 15, "convention": "opengl"}},
            Camera.from_intrinsics(50, 46, 25, 15, W, H, eye=(3, 2, 4), target=(0.5, -0.5, 0), convention="opengl"),
        ),
        (
            {**eye, "ortho": {"half_width": 2.5, "half_height": 1.5}},
            Camera.orthographic(2.5, 1.5, eye=(3, 2, 4), target=(0.5, -0.5, 0), width=W, height=H),
        ),
        (
            {"azimuth": 30, "elevation": 20, "ortho": {}},
            Camera.around_bounds(fb, 30, 20, ortho=(hh * W / H, hh), **orbit),
        ),
        (
            {"azimuth": 120, "elevation": 35, "intrinsics": {"fx": 50, "fy": 50, "cx": 20, "cy": 18}},
            Camera.around_bounds(fb, 120, 35, intrinsics=(50, 50, 20, 18), **orbit),
        ),
        ({"azimuth": 200, "elevation": 10}, Camera.around_bounds(fb, 200, 10, fov_y_deg=50, **orbit)),
    ]


def test_batch_projections_match_the_library_and_resume(renderer, tmp_path, boxes):
    """Each camera-list entry renders as the library does through its Camera; the
    manifest's view is that Camera (Camera(**view)) with its projection recorded;
    index.html names the projection; a changed projection re-renders its item only."""
    soup = hb.to_soup(str(boxes))
    cases = _batch_cameras(frame_bounds(soup))
    cams, out = tmp_path / "cams.json", tmp_path / "out"
    cams.write_text(json.dumps([c for c, _ in cases]))

    def run():
        # Settings() given: 0.5 view units, the library call's radius below (None: half the framed radius)
        kw = dict(width=W, height=H, npy=True, renderer=renderer, quiet=True)
        return run_batch([str(boxes)], str(cams), out, Settings(), **kw)

    assert run()["ok"] == len(cases)
    recs = read_manifest(str(out / MANIFEST))
    for k, (_, cam) in enumerate(cases):
        r = recs[f"boxes_v{k:03d}"]
        assert Camera(**r["view"]) == cam and r["projection"] == cam.kind
        assert r["view"]["intrinsics"] == (None if cam.intrinsics is None else list(cam.intrinsics))
        np.testing.assert_array_equal(np.load(out / r["outputs"]["npy"]), renderer.render(soup, cam, Settings()).ao)
    index = (out / INDEX).read_text()
    assert index.count("orthographic, half extents") == 2 and index.count("perspective, intrinsics") == 2
    assert index.count("perspective, fov 50 deg") == 1
    # Resume: nothing to do; a changed orthographic extent re-renders that view only.
    s = run()
    assert (s["skipped"], s["rendered"]) == (len(cases), 0)
    entries = [c for c, _ in cases]
    entries[2] = {**entries[2], "ortho": {"half_height": 0.9}}
    cams.write_text(json.dumps(entries))
    s = run()
    assert (s["skipped"], s["rendered"]) == (len(cases) - 1, 1)
    assert read_manifest(str(out / MANIFEST))["boxes_v002"]["view"]["ortho"] == [0.9 * W / H, 0.9]


def test_orbit_ortho_defaults_to_the_bounding_sphere():
    """An orbit "ortho": {} sees ORBIT_ORTHO_MARGIN framed bounding radii above and
    below the centre, whatever the mesh's size (the whole bounding sphere fits)."""
    from hbao_wgpu.batch import resolve_camera

    for scale in (1e-3, 1.0, 1e3):
        box = np.array([[-1.0, -2.0, -0.5], [1.0, 2.0, 0.5]]) * scale
        cam = resolve_camera({"kind": "orbit", "azimuth": 0, "elevation": 0, "ortho": {}}, box, 40, 20)
        r = np.sqrt(1 + 4 + 0.25) * scale
        assert cam.kind == "orthographic" and np.isclose(cam.ortho[1], 1.1 * r, rtol=1e-12)
        assert np.isclose(cam.ortho[0], 2 * cam.ortho[1], rtol=1e-12)  # the aspect, 40 / 20
        assert min(cam.ortho) > r  # the sphere fits both ways


def test_bad_camera_list_projection_stops_the_cli_batch(tmp_path, boxes, capsys):
    """A camera whose intrinsics do not fit the batch's image size is refused before
    anything is rendered (exit status 2), although the entry gives no size itself."""
    cams, out = tmp_path / "cams.json", tmp_path / "out"
    cams.write_text(
        json.dumps([{"azimuth": 0, "elevation": 0, "intrinsics": {"fx": 40, "fy": 40, "cx": 1e5, "cy": 8}}])
    )
    argv = ["batch", str(boxes), "--out", str(out), "--cameras", str(cams), "--width", "16", "--height", "16"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"camera list {cams}: entry 0: camera intrinsics cx = 100000.0 puts the principal point" in err, err
    assert not (out / MANIFEST).exists()


def test_camera_objects_as_batch_views_keep_their_projection():
    """run_batch(views=[Camera, ...]): each view resolves to the very Camera given,
    intrinsics and orthographic ones included (their spec is the Camera's projection)."""
    from hbao_wgpu.batch import resolve_camera, view_specs

    given = [
        Camera.from_intrinsics(30, 28, 10.5, 9, 24, 20, eye=(1, 2, 3), convention="opengl"),
        Camera.orthographic(half_height=0.7, eye=(1, 2, 3), target=(0, 1, 0), near=1e-6, far=1e3, width=24, height=20),
        Camera(eye=(1, 2, 3), fov_y_deg=33, width=24, height=20),
    ]
    specs = view_specs(given, (8, 8))
    assert [s.get("fov_y_deg") for s in specs] == [None, None, 33.0]
    assert [resolve_camera(s, np.zeros((2, 3)), 8, 8) for s in specs] == given
