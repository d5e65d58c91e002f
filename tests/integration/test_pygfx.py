"""hbao_wgpu.integrations.pygfx: HBAOPass in a pygfx renderer, offscreen (lavapipe).

Skipped when pygfx is not installed (pip install '.[pygfx]' in the clone; CI's test job
installs it); when it is installed, anything that breaks fails."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

if importlib.util.find_spec("pygfx") is None:
    pytest.skip("pygfx is not installed: pip install '.[pygfx]' in the clone", allow_module_level=True)

import pygfx as gfx  # noqa: E402
from rendercanvas.offscreen import RenderCanvas  # noqa: E402

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.integrations.pygfx import HBAOPass  # noqa: E402

pytestmark = pytest.mark.usefixtures("adapter")  # pygfx makes its own device

W, H = 80, 60
QUARTER_TURN_X = (-0.7071068, 0.0, 0.0, 0.7071068)  # plane_geometry's xy plane onto y = 0
SETTINGS = hb.Settings(radius=0.5, strength=1.5)


def _scene(wall: bool) -> gfx.Scene:
    """A white unlit floor (y = 0), and with `wall` a white unlit wall at z = -1: a crease."""
    s = gfx.Scene()
    white = gfx.MeshBasicMaterial(color="#ffffff")
    floor = gfx.Mesh(gfx.plane_geometry(20, 20), white)
    floor.local.rotation = QUARTER_TURN_X
    s.add(floor)
    if wall:
        w = gfx.Mesh(gfx.plane_geometry(20, 6), white)
        w.local.position = (0, 3, -1)
        s.add(w)
    return s


def _camera() -> gfx.PerspectiveCamera:
    cam = gfx.PerspectiveCamera(60, W / H, depth_range=(0.1, 40))
    cam.local.position = (0, 1.2, 2.0)
    cam.look_at((0, 0.2, -1))
    return cam


def _render(wall: bool, with_ao: bool) -> tuple[np.ndarray, gfx.PerspectiveCamera]:
    """The image (H, W, 3) float64 in [0, 1], without anti-aliasing or supersampling so
    pixels line up between the two renders."""
    canvas = RenderCanvas(size=(W, H), pixel_ratio=1)
    renderer = gfx.renderers.WgpuRenderer(canvas, pixel_ratio=1, pixel_scale=1, ppaa="none")
    cam, s = _camera(), _scene(wall)
    if with_ao:
        renderer.effect_passes = [HBAOPass(cam, SETTINGS), *renderer.effect_passes]
    canvas.request_draw(lambda: renderer.render(s, cam))
    img = np.asarray(canvas.draw())[..., :3].astype(np.float64) / 255
    return img, cam


def _crease_row(cam) -> int:
    """The image row where the crease (y = 0, z = -1) crosses the image's middle column."""
    p = cam.camera_matrix @ np.array([0.0, 0.0, -1.0, 1.0])
    return int((1 - p[1] / p[3]) / 2 * H)


def test_ao_darkens_the_crease():
    """With the pass, the pixels just above and below the crease line are darker than
    without it (measured: band mean 0.84, darkest 0.78, against 1.0), and every pixel
    is finite, in [0, 1] and no brighter than without (AO only darkens)."""
    before, cam = _render(wall=True, with_ao=False)
    after, _ = _render(wall=True, with_ao=True)
    row = _crease_row(cam)
    band = slice(max(row - 2, 0), row + 3), slice(W // 4, 3 * W // 4)
    assert np.all(np.isfinite(after)) and after.min() >= 0.0
    assert np.all(after <= before + 1.5 / 255)  # 8-bit rounding of the composite
    assert before[band].mean() > 0.95  # unlit white: without AO the crease is not darker
    assert after[band].mean() < before[band].mean() - 0.1


def test_open_plane_is_left_as_it_is():
    """A plane alone (with sky behind it) has nothing to occlude it: the pass leaves it
    within 2/255 (measured: unchanged, 0/255; the bound allows a flat surface's
    self-occlusion at grazing angles on other drivers, and 8-bit rounding)."""
    before, _ = _render(wall=False, with_ao=False)
    after, _ = _render(wall=False, with_ao=True)
    assert np.all(np.isfinite(after))
    assert np.abs(after - before).max() <= 2 / 255


def test_pass_checks_its_arguments():
    with pytest.raises(TypeError, match="pygfx Camera"):
        HBAOPass("camera")
    with pytest.raises(ValueError, match="radius_unit='view'"):
        HBAOPass(_camera(), radius_unit="scene")


# Run in a process of its own: pygfx's device is made once per process, with limits set
# before it is made.
_DEFAULT_LIMITS_SCRIPT = """
import json, sys
import numpy as np
import wgpu
from hbao_wgpu.gpu.limits import default_limits
sys.path.insert(0, {tests!r})
adapter = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
wgpu.preconfigure_default_device("pygfx", required_limits=default_limits(adapter))
import test_pygfx as t
before, cam = t._render(wall=True, with_ao=False)
after, _ = t._render(wall=True, with_ao=True)
row = t._crease_row(cam)
band = slice(max(row - 2, 0), row + 3), slice(t.W // 4, 3 * t.W // 4)
device = wgpu.utils.get_default_device()
print(json.dumps({{
    "storage_limit": device.limits["max-storage-textures-per-shader-stage"],
    "before": float(before[band].mean()), "after": float(after[band].mean()),
    "finite": bool(np.all(np.isfinite(after))),
}}))
"""


def test_pass_runs_on_a_device_with_webgpu_default_limits():
    """pygfx's device made with exactly WebGPU's default limits (what a pygfx user's may
    hold): the pass still darkens the crease, as on the full device."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    tests = str(Path(__file__).resolve().parent)
    code = _DEFAULT_LIMITS_SCRIPT.format(tests=tests)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["storage_limit"] == 4  # WebGPU's default, not the adapter's own
    assert got["finite"] and got["before"] > 0.95 and got["after"] < got["before"] - 0.1, got
