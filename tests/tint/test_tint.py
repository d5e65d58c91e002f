"""Issue 24: every pipeline variant the Renderer builds compiles on a second WebGPU
implementation, Dawn (its WGSL compiler Tint, the npm package `webgpu` in Node:
tests/tint/check_wgsl.mjs).  Core mode must accept every one; what compatibility
mode rejects is listed (test-artifacts/tint/compat.txt and a warning), not failed.

The variants come from the Renderer itself (hbao_wgpu/gpu/variants.py: its entry
points over a grid of small scenes, both read kinds), so a new pass or constant is
checked without a list to keep up to date; test_the_variants_cover_every_axis fails
when the grid stops reaching one of the axes the issue names."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import warnings
from collections import Counter
from pathlib import Path

import pytest

from hbao_wgpu.gpu.external import OUT_FORMATS
from hbao_wgpu.gpu.shaders import READS
from hbao_wgpu.gpu.variants import dump, merge, renderer_variants
from hbao_wgpu.params import UNROLL_STEPS

from helpers import ON_CI, REPO

HERE = Path(__file__).resolve().parent
INSTALL = "cd tests/tint && npm ci --ignore-scripts"
ARTIFACTS = Path(os.environ.get("HBAO_TEST_ARTIFACTS", REPO / "test-artifacts")) / "tint"


@pytest.fixture(scope="module")
def node() -> str:
    """The node executable with the webgpu package installed here; skip locally, fail on CI."""
    node = shutil.which("node")
    if node is None or not (HERE / "node_modules" / "webgpu" / "package.json").is_file():
        why = "no node on PATH" if node is None else "the npm package webgpu is not installed"
        msg = f"the Tint check needs node (v18+) and the npm package webgpu ({why}): {INSTALL}"
        if ON_CI:
            pytest.fail(f"CI must run the Tint check: {msg}", pytrace=False)
        pytest.skip(msg)
    return node


@pytest.fixture(scope="module")
def variants(renderer):
    """Every variant both read kinds build, each on a device of its own (`renderer`: the
    session's adapter check, skip or fail without one)."""
    return merge(*(renderer_variants(r) for r in READS))


@pytest.fixture(scope="module")
def report(node, variants, tmp_path_factory):  # node first: no recording where the check cannot run
    folder = tmp_path_factory.mktemp("wgsl")
    dump(variants, folder)
    out = folder / "report.json"
    # Dawn's OpenGL ES backend finds Mesa's llvmpipe through EGL without a display
    env = {**os.environ, "EGL_PLATFORM": "surfaceless", "XDG_RUNTIME_DIR": os.environ.get("XDG_RUNTIME_DIR", "/tmp")}
    run = subprocess.run(
        [node, str(HERE / "check_wgsl.mjs"), str(folder), str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0 and out.is_file(), f"check_wgsl.mjs failed ({run.returncode}):\n{run.stderr[-4000:]}"
    rep = json.loads(out.read_text())
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "report.json").write_text(json.dumps(rep, indent=1))
    return rep


def _values(variants, shader: str, key: str) -> set:
    return {v.constants.get(key) for v in variants if v.shader == shader}


def test_the_variants_cover_every_axis(variants):
    """Each axis of issue 24's list is reached: read kinds, estimators, layer counts (and
    the 'auto' probe), both loop forms, resolutions, tiles on and off, depth MIPs,
    projections, encodings, blur kinds, input kinds, depth kinds, export formats."""
    shaders = Counter(v.shader for v in variants)
    hbao = [v for v in variants if v.shader == "hbao"]
    assert {r for v in hbao for r in v.reads} == set(READS)
    assert _values(variants, "hbao", "ESTIMATOR") == {0, 1}
    assert _values(variants, "hbao", "LAYERS") == {None, 2} and True in _values(variants, "hbao", "LAYER2_EMPTY")
    for est in (0, 1):  # one layer: the masked loop and the pairs (march.wgsl, "Loop forms")
        unroll = UNROLL_STEPS[("hbao", "gtao")[est], 1]
        steps = {v.constants["STEPS"] for v in hbao if v.constants["ESTIMATOR"] == est and "LAYERS" not in v.constants}
        assert min(steps) <= unroll < max(steps), (est, steps)
    assert _values(variants, "hbao", "PAIR_LOADS") == {None, 0}  # both shader forms (Renderer(forms=...))
    for shader in ("hbao", "upsample", "tiles", "tiles_upsample", "downsample"):
        assert {None, 2, 4} <= _values(variants, shader, "RES_FACTOR") | {None}, shader
    for shader in ("hbao", "blur", "upsample"):
        assert _values(variants, shader, "TILED") == {None, 1}, shader
    assert _values(variants, "hbao", "DEPTH_MIPS") == {None, 1} and shaders["depth_mips"]
    for shader in ("hbao", "gbuffer", "gbuffer_peel", "linearize_depth", "upsample", "import_depth", "normals"):
        assert _values(variants, shader, "ORTHO") == {None, 1}, shader
    assert _values(variants, "gbuffer", "DEPTH_ENCODING") == {0, 1}
    assert _values(variants, "linearize_depth", "DEPTH_ENCODING") == {0, 1}
    assert _values(variants, "blur", "BILATERAL") == {0, 1} and _values(variants, "blur", "AXIS") == {0, 1}
    assert _values(variants, "import_depth", "DEPTH_KIND") == {0, 1}
    assert {0, 1} <= _values(variants, "import_depth", "HAS_NORMALS") and 1 in _values(
        variants, "import_depth", "LAYER2"
    )
    assert {f"export_{f}" for f in OUT_FORMATS} <= set(shaders)
    assert {"gbuffer_peel", "layer_pair", "layer_probe", "normals"} <= set(shaders)
    render = [v for v in variants if v.kind == "render"]
    assert {v.shader for v in render} == {"gbuffer", "gbuffer_peel"}
    assert all(v.descriptor["fragment"]["targets"] and v.descriptor["depthStencil"] for v in render)
    assert all(len(v.descriptor["layout"]) == 2 for v in variants if v.kind == "compute")  # the Renderer's own layouts


def test_core_mode_compiles_every_variant(report, variants):
    """Dawn in core mode (null backend: Tint's validation, Dawn's pipeline checks) accepts
    every variant's module and pipeline.  A pipeline over the device's limits is a
    limits matter (issue 24, item 2), listed in the report and a warning, not a WGSL error."""
    core = report["modes"]["core"]
    assert core.get("adapter"), core.get("error")
    assert report["variants"] == len(variants)
    errors = [f for f in core["failures"] if f["category"] == "shader"] + [{"stray": s} for s in core["stray"]]
    assert not errors, "Tint (core) rejects:\n" + "\n".join(json.dumps(e)[:600] for e in errors[:20])
    limits = [f for f in core["failures"] if f["category"] == "limit"]
    if limits:
        warnings.warn(f"{len(limits)} variants exceed the null adapter's limits: {ARTIFACTS}/report.json", stacklevel=1)


def test_compat_mode_rejections_are_listed(report, variants):
    """Compatibility mode (Dawn's OpenGL ES backend on llvmpipe where EGL finds it, else
    the null backend) is run on every variant; what it rejects is written to
    test-artifacts/tint/compat.txt, one line per shader and message with its count."""
    compat = report["modes"]["compat"]
    assert compat.get("adapter"), compat.get("error")
    assert compat["adapter"]["core"] is False  # a compatibility device, not core behind the name
    failures = compat["failures"]
    assert all(f["message"] for f in failures)

    def row(f) -> str:  # Dawn's first line, and where the layout failed, the shader's own verdict
        first = f["message"].strip().splitlines()[0]
        if f["stage"] != "layout":
            return first
        return f"{first} (layout 'auto': {(f['auto'] or 'accepted').strip().splitlines()[0]})"

    rows = Counter((f["shader"], row(f)) for f in failures)
    adapter = compat["adapter"]
    lines = [f"# Dawn compatibility mode ({adapter['backend']}: {adapter['name']}): {len(failures)} of {len(variants)}"]
    lines += [f"{n:4d}  {shader}: {msg}" for (shader, msg), n in sorted(rows.items())]
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "compat.txt").write_text("\n".join(lines) + "\n")
    if failures:
        head = f"{len(failures)} of {len(variants)} variants rejected in WebGPU compatibility mode ({ARTIFACTS}):"
        warnings.warn("\n".join([head, *lines[1:]]), stacklevel=1)
