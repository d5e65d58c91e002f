"""The kept benchmarks: their --quick runs finish, write the JSON they promise, and
leave the committed results alone; the ceiling kernel loads exactly the texels the
HBAO march loads."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.camera import Projection
from hbao_wgpu.gpu.resources import NOISE_SIZE
from hbao_wgpu.noise import noise_texture
from hbao_wgpu.params import gpu_constants, hbao_constants, resolution_factor
from hbao_wgpu.validation import twin

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"
RECORD_KEYS = {"command", "adapter", "cpu_count", "load_average_start", "load_average_end", "date"}


def _committed() -> list[Path]:
    """The committed results a quick run must leave alone (the corpus benchmark's, which
    another tool writes, aside: tests/integration/test_corpus_benchmark_smoke.py)."""
    results = [p for p in sorted((BENCH / "results").iterdir()) if not p.name.startswith("corpus_accuracy")]
    return [*results, ROOT / "docs" / "img" / "scaling.png"]


def _snapshot():
    return {p: (p.stat().st_mtime_ns, p.read_bytes()) if p.exists() else None for p in _committed()}


def _run_quick(script: str, *args: str, limit_s: float = 30) -> dict:
    """Run `script [args] --quick`; returns its JSON (the path it printed last)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_RUNTIME_DIR": "/tmp"}
    before = _snapshot()
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(BENCH / script), *args, "--quick"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    # A quick run takes 8-12 s on lavapipe with 2 cores (mostly imports and device
    # creation), up to ~25 s when other jobs load the cores; a full run takes minutes,
    # so 30 s still catches a --quick that fell back to the full sizes.
    assert elapsed < limit_s, f"{script} {' '.join(args)} --quick took {elapsed:.1f} s"
    assert _snapshot() == before, "a --quick run changed the committed results"
    written = Path(proc.stdout.strip().splitlines()[-1].removeprefix("wrote "))
    assert written.is_file() and written.resolve() not in {p.resolve() for p in _committed()}
    return json.loads(written.read_text())


def _check_record(doc: dict, command: str, part: str | None = None) -> None:
    """The run's record (benchmarks/_bench.py run_record, at the top of `doc` or in its
    `part`; the end load at the top) names the command that made it."""
    record = {**doc, **(doc[part] if part else {})}
    assert RECORD_KEYS <= set(record), RECORD_KEYS - set(record)
    assert record["command"].startswith(f"python benchmarks/{command}") and record["command"].endswith("--quick")


@pytest.mark.gpu
@pytest.mark.slow
def test_gather_ceiling_quick_run():
    doc = _run_quick("gather_ceiling.py")
    _check_record(doc, "gather_ceiling.py")
    rows = doc["results"]
    assert {r["setting"] for r in rows} == {"default", "low", "medium", "high", "ultra"}
    for r in rows:
        assert r["hbao_ms"]["min"] > 0 and r["ceiling_ms"]["min"] > 0
        assert r["ratio_median"] > 0 and r["hbao_ms"]["n"] == r["ceiling_ms"]["n"] == 2
        lo, mid, hi = r["ratio_quartiles"]
        assert 0 < lo <= mid <= hi and mid == pytest.approx(r["ratio_median"])  # two runs: the median is the middle
        # the cross-checks of the marker-pass timing: process CPU time and the frame's own pass time
        assert r["ratio_cpu"] > 0 and r["hbao_cpu_ms"]["min"] > 0 and r["ceiling_cpu_ms"]["min"] > 0
        assert r["frame_hbao_ms"]["n"] == 2 and r["frame_over_alone"] > 0


@pytest.mark.gpu
@pytest.mark.slow
def test_scaling_quick_run():
    doc = _run_quick("times.py", "scaling")
    _check_record(doc, "times.py scaling")
    res = doc["results"]
    assert set(res) == {"pixels", "taps", "triangles"}
    for part, key in (("pixels", "hbao"), ("taps", "hbao_vs_taps"), ("triangles", "gbuffer_vs_triangles")):
        assert np.isfinite(res[part]["fits"][key]["slope"]), (part, key)
    for part in ("pixels", "taps", "triangles"):
        assert len(res[part]["rows"]) >= 2, part
    assert Path(doc["plot"]).is_file()


def _reference_sums(gbuffer, settings, proj, w, h):
    """NumPy: per pixel, the sum of the view z that hbao.wgsl's marches load, from the
    twin's marching pixels and march loop (the twin follows hbao.wgsl step by step,
    tests/gpu/test_march.py::test_gpu_matches_twin), with hbao.wgsl main's directions; 1 where the pass
    writes 1 without marching.  At the AO resolution of the settings, as the pass runs."""
    f32 = np.float32
    settings = settings.for_size(w, h)  # resolution 'auto', as the renderer resolves it
    p = gpu_constants(settings, proj, w, h, resolution_factor(settings))
    c = hbao_constants(settings, NOISE_SIZE)
    gbuffer = twin.at_ao_resolution(gbuffer, settings)
    zbuf = twin.linearize_depth(gbuffer, p, settings.depth_encoding)
    noise = noise_texture(settings.noise, NOISE_SIZE, settings.noise_seed).astype(f32)
    px = twin.marching_pixels(gbuffer, zbuf, noise, p, c)
    ctx, groups = twin._Ctx(zbuf, p, c), f32(c["DIRECTIONS"] // 4)
    turn = np.array([np.cos(twin.HALF_PI / groups), np.sin(twin.HALF_PI / groups)], f32)
    a0 = (twin.HALF_PI * px.rot / groups).astype(f32)
    dx, dy = np.cos(a0).astype(f32), np.sin(a0).astype(f32)
    total = np.zeros(len(px.iy), f32)
    for k in range(c["DIRECTIONS"] // 2):
        dir_px = np.stack([dx, dy] if k % 2 == 0 else [-dy, dx], axis=-1).astype(f32)
        if k % 2:
            dx, dy = (dx * turn[0] - dy * turn[1]).astype(f32), (dx * turn[1] + dy * turn[0]).astype(f32)
        for sign in (1, -1):
            part = np.zeros(len(px.iy), f32)
            for st in twin._steps(ctx, px, sign * dir_px):
                # d = ray * -z - pos with ray z = -1: the loaded z is d.z + pos.z
                part += np.where(st.use, st.d[:, 2] + px.pos[:, 2], f32(0))
            total += part
    out = np.ones(gbuffer.shape[:2], f32)
    out[px.iy, px.ix] = total
    return out


@pytest.mark.parametrize(("preset", "resolution"), [("default", "full"), ("low", "quarter"), ("high", "half")])
def test_ceiling_kernel_loads_what_the_twin_marches(renderer, preset, resolution):
    sys.path.insert(0, str(BENCH))
    try:
        import gather_ceiling
    finally:
        sys.path.remove(str(BENCH))
    r = renderer
    settings = gather_ceiling.compared_settings()[preset].replace(resolution=resolution)  # every AO resolution
    cam = hb.demo_camera(64, 48)
    res = r.render(hb.demo_scene(), cam, settings, intermediates=True)
    got = gather_ceiling.Ceiling(r).sums(cam, settings)
    want = _reference_sums(res.gbuffer, settings, Projection.from_camera(cam), 64, 48)
    # A sample on a texel boundary may floor() to the neighbour when the GPU's
    # cos/sin differ from NumPy's by an ulp, and the sums' order of additions is
    # the same but fused differently: 1e-4 relative covers rounding; a pixel whose
    # marches load other texels (a different pattern) differs by far more.
    close = np.isclose(got, want, rtol=1e-4, atol=1e-4)
    assert close.mean() > 0.99, f"{(~close).sum()} of {close.size} pixels differ"
    assert (want != 1).sum() > 0.5 * want.size  # most pixels march: the comparison is not vacuous


@pytest.mark.gpu
@pytest.mark.slow
def test_times_passes_and_presets_quick_runs():
    """times.py passes and presets: every pass's time per size, every preset at every
    AO resolution (the rows the docs' tables read, benchmarks/tables.py)."""
    doc = _run_quick("times.py", "passes")
    _check_record(doc, "times.py passes")
    (row,) = doc["results"]
    assert (row["width"], row["height"], row["runs"]) == (64, 64, 1)
    assert row["hbao_ms_median"] > 0 and row["gbuffer_ms_median"] > 0 and row["wall_ms_median"] > 0
    doc = _run_quick("times.py", "presets")
    _check_record(doc, "times.py presets")
    assert {r["setting"].split("/")[1] for r in doc["results"]} == {"full", "half", "quarter"}
    assert all(r["passes_ms"]["hbao"]["median"] > 0 and r["wall_ms"]["n"] == 1 for r in doc["results"])


@pytest.mark.gpu
@pytest.mark.slow
def test_times_effects_quick_run():
    """times.py effects: each effect's pass on and off, and its Markdown tables beside the JSON."""
    doc = _run_quick("times.py", "effects")
    _check_record(doc, "times.py effects")
    assert doc["size"] == 64 and len(doc["rows"]) >= 10
    assert all(r["on_ms"] > 0 for r in doc["rows"])
    # a blur's "off" is blur='none', which runs no blur pass: 0 ms, not a missing time
    assert all(r["off_ms"] > 0 if r["pass_"] == "hbao" else r["off_ms"] == 0 for r in doc["rows"])
    assert doc["totals"]["all_effects"]["total"] > 0


@pytest.mark.gpu
@pytest.mark.slow
def test_call_overhead_quick_runs():
    """call_overhead.py (its default part, split) and its readback part: a call's parts
    add up to its wall time, and every read-back mode is timed at every size (the
    startup part: tests/integration/test_startup_benchmark_smoke.py)."""
    doc = _run_quick("call_overhead.py")
    _check_record(doc, "call_overhead.py", "run")
    (row,) = doc["results"]
    m = row["median_ms"]
    assert (row["width"], row["runs"]) == (128, 3) and m["gpu_passes"] > 0
    assert m["not_gpu"] == pytest.approx(m["wall"] - m["gpu_passes"])
    doc = _run_quick("call_overhead.py", "readback")
    _check_record(doc, "call_overhead.py readback", "meta")
    (row,) = doc["rows"]
    assert set(row["wall_ms"]) == {"gpu", "ao_read", "numpy"} and row["wall_ms"]["gpu"]["n"] == 3


@pytest.mark.gpu
@pytest.mark.slow
def test_shader_ab_quick_runs():
    """shader_ab.py: the working tree's shaders against HEAD's, and its named comparisons
    (tiles on and off, depth_mips on and off), each timing both sides of every case."""
    doc = _run_quick("shader_ab.py")
    assert set(doc["rows"]) == {"defaults"} and doc["rows"]["defaults"]["ratio_gpu"] > 0
    doc = _run_quick("shader_ab.py", "tiles")
    _check_record(doc, "shader_ab.py tiles")
    assert len(doc["rows"]) == 4 and doc["size"] == [256, 256]
    for name, row in doc["rows"].items():
        assert 0 <= row["covered"] <= 1 and row["on"]["hbao_ms"]["n"] == row["off"]["hbao_ms"]["n"] == 2, name
    assert doc["rows"]["empty frame"]["covered"] == 0 < doc["rows"]["demo (full frame)"]["covered"]
    doc = _run_quick("shader_ab.py", "depth_mips")
    _check_record(doc, "shader_ab.py depth_mips")
    assert {"defaults", "low", "medium", "high", "ultra"} <= set(doc["rows"])
    assert all(row["ratio_on_off"]["hbao_and_mips"] > 0 for row in doc["rows"].values())


@pytest.mark.gpu
@pytest.mark.slow
def test_batch_throughput_quick_run():
    """batch_throughput.py: the loop, run_batch and the CLI each render every item."""
    doc = _run_quick("batch_throughput.py", limit_s=60)  # the CLI part starts a process of its own
    assert doc["command"].endswith("--quick")
    (row,) = doc["throughput"]["rows"]
    assert (row["size"], row["items"]) == (32, 5)
    assert row["loop_items_per_s"] > 0 and row["batch_items_per_s"] > 0 and row["cli_items_per_s_end_to_end"] > 0


def test_gather_ceiling_floors_are_the_defaults_less_what_they_name(monkeypatch, capsys):
    """--floors adds the defaults without snapping ('nosnap') and without attenuation as
    well ('bare'), each differing from the defaults in those fields alone (else the rows
    would measure something else as well); --only keeps the named settings and refuses
    a name it does not know, saying which ones it knows."""
    monkeypatch.syspath_prepend(str(BENCH))
    import gather_ceiling

    base = gather_ceiling.compared_settings()
    assert not set(gather_ceiling.FLOORS) & set(base)
    with_floors = gather_ceiling.compared_settings(floors=True)
    default = dataclasses.asdict(with_floors["default"])
    for name, changed in gather_ceiling.FLOORS.items():
        got = dataclasses.asdict(with_floors[name])
        assert {k for k in got if got[k] != default[k]} == set(changed), name
        assert all(got[k] == v != default[k] for k, v in changed.items()), name
    args = gather_ceiling.parse_args(["--floors", "--only", "default,bare"])
    assert args.only == ["default", "bare"]
    with pytest.raises(SystemExit):
        gather_ceiling.parse_args(["--only", "bare"])  # a floor without --floors
    assert "unknown setting(s) bare" in capsys.readouterr().err


@pytest.mark.gpu
def test_shader_ab_times_a_base_that_lacks_a_newer_constant(renderer, monkeypatch, tmp_path):
    """benchmarks/shader_ab.py builds a base version's pipelines from its own shaders with
    this checkout's constants: a constant its shaders do not declare (one added since,
    like UNROLL_STEPS) is left out rather than rejected by wgpu.  The base here is the
    checkout's shaders with UNROLL_STEPS made a plain const (what an older march.wgsl
    amounts to), so the override is undeclared while the shader still compiles; it
    renders the same AO as the checkout at the defaults (8 unrolled steps either way)."""
    monkeypatch.syspath_prepend(str(BENCH))
    import shader_ab

    base = tmp_path / "wgsl"
    shutil.copytree(ROOT / "wgsl", base)
    march = base / "march.wgsl"
    text = march.read_text()
    assert text.count("override UNROLL_STEPS: u32 = 8u;") == 1
    march.write_text(text.replace("override UNROLL_STEPS: u32 = 8u;", "const UNROLL_STEPS: u32 = 8u;"))
    s = hb.Settings(blur="none", layers=1)
    mesh, cam = hb.demo_scene(), hb.demo_camera(48, 40)
    old = shader_ab.renderer_from_shaders(renderer.device, base, [s], mesh, cam, renderer.reads)
    got = old.render(mesh, cam, s, intermediates=True).raw_ao
    want = renderer.render(mesh, cam, s, intermediates=True).raw_ao
    np.testing.assert_array_equal(got, want)


@pytest.mark.gpu
def test_shader_ab_runs_a_base_without_tile_lists_over_the_whole_image(renderer, monkeypatch, tmp_path):
    """A base from before the tile lists maps its workgroups by their global id: over a
    list it would march the image's first tiles in place of the listed ones.  The base
    here is the checkout's shaders with the HBAO march's list mapping taken out (what an
    older march.wgsl amounts to): shader_ab runs it with Renderer.tiles off, and it
    renders the same AO as the checkout (with tiles on it would not: the sparse frame's
    listed tiles are not its first ones)."""
    monkeypatch.syspath_prepend(str(BENCH))
    import shader_ab

    base = tmp_path / "wgsl"
    shutil.copytree(ROOT / "wgsl", base)
    march = base / "march.wgsl"
    text = march.read_text()
    assert text.count("    if TILED {") == 1 and shader_ab.has_tile_lists(base)
    march.write_text(text.replace("    if TILED {", "    if false {"))
    assert not shader_ab.has_tile_lists(base)
    s = hb.Settings(blur="none", layers=1, resolution="full")
    # a sphere off centre: its tiles are not the image's first ones
    mesh = trimesh.creation.icosphere(subdivisions=2)
    cam = hb.Camera(eye=(2.0, 0.5, 3.0), target=(0, 0, 0), fov_y_deg=50, near=0.1, far=20, width=64, height=48)
    old = shader_ab.renderer_from_shaders(renderer.device, base, [s], mesh, cam, renderer.reads)
    assert not old.tiles
    got = old.render(mesh, cam, s, intermediates=True).raw_ao
    want = renderer.render(mesh, cam, s, intermediates=True).raw_ao
    np.testing.assert_array_equal(got, want)
