"""Issue #26, second round of hostile inputs, the parts that render: no NaN from depths
at or beyond float32, the pygfx pass's settings refused when it is made, encode_ao's
mip levels, and the batch's stops, resumes and ids on a real device."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb

from helpers import demo, fg_mask

BLURS = ["bilateral", "gaussian", "none"]


@pytest.fixture(scope="module")
def linear_gbuffer(renderer):
    mesh, cam = demo(48)
    g = renderer.render(mesh, cam, hb.Settings(depth_encoding="linear"), intermediates=True).gbuffer
    return g.astype(np.float64), cam


def _sixteen(g):
    return np.argwhere(fg_mask(g))[::17][:16]


# ---------------------------------------------------------------- 1: no NaN from a huge depth
@pytest.mark.parametrize("blur", BLURS)
@pytest.mark.parametrize("normals", [True, False], ids=["normals", "depth only"])
def test_depth_beyond_float32_is_refused_before_the_gpu(renderer, linear_gbuffer, monkeypatch, blur, normals):
    """16 pixels at 1e300 gave 80 NaN pixels through the bilateral blur (AO 1 through
    the Gaussian one): refused now, before any GPU work."""
    g, cam = linear_gbuffer
    g = g.copy()
    for i, j in _sixteen(g):
        g[i, j, 3] = 1e300
    monkeypatch.setattr(renderer, "_run", lambda *a, **k: pytest.fail("GPU work before the check"))
    s = hb.Settings(depth_encoding="linear", blur=blur)
    with pytest.raises(ValueError, match="'linear' depth .* 16 pixels"):
        renderer.render_gbuffer_input(g[..., :3] if normals else None, g[..., 3], cam, s)


@pytest.mark.parametrize("blur", BLURS)
@pytest.mark.parametrize("estimator", ["hbao", "gtao"])
@pytest.mark.parametrize("normals", [True, False], ids=["normals", "depth only"])
def test_depths_up_to_float32_max_give_finite_ao(renderer, linear_gbuffer, blur, estimator, normals):
    """Every depth the check lets through, up to the float32 maximum, gives finite AO in
    [0, 1] through each blur: the bilateral blur's weights cannot spread a NaN."""
    g, cam = linear_gbuffer
    g = g.copy()
    for k, (i, j) in enumerate(_sixteen(g)):
        g[i, j, 3] = (float(np.finfo(np.float32).max), 3e38, 1e30, 1e-30)[k % 4]
    s = hb.Settings(depth_encoding="linear", blur=blur, estimator=estimator)
    ao = renderer.render_gbuffer_input(g[..., :3] if normals else None, g[..., 3], cam, s).ao
    assert np.isfinite(ao).all() and ao.min() >= 0.0 and ao.max() <= 1.0


# ---------------------------------------------------------------- 3: the pygfx pass's settings
@pytest.mark.parametrize(
    "fields, needle",
    [({"layers": 2}, "cannot use layers=2"), ({"guard_band": 0.5}, "cannot use guard_band=0.5")],
    ids=["layers=2", "guard_band"],
)
def test_pygfx_pass_refuses_settings_it_cannot_draw(adapter, fields, needle):
    """HBAOPass(layers=2) and (guard_band=0.5) were made; each draw then logged "Draw
    error" and canvas.draw() returned a black frame without raising."""
    pytest.importorskip("pygfx")
    import pygfx as gfx

    from hbao_wgpu.integrations.pygfx import HBAOPass

    cam = gfx.PerspectiveCamera(60, 4 / 3, depth_range=(0.1, 40))
    with pytest.raises(ValueError, match=needle):
        HBAOPass(cam, radius=0.5, **fields)
    HBAOPass(cam, radius=0.5, layers="auto")  # one layer given: 'auto' marches one


@pytest.mark.parametrize("name", ["low", "medium", "high", "ultra"])
def test_pygfx_pass_takes_every_preset_by_name(adapter, name):
    """A preset name is the preset as far as pygfx's one depth buffer allows: high and ultra
    set a guard band, which HBAOPass drops for a name (and refuses when asked for)."""
    pytest.importorskip("pygfx")
    import pygfx as gfx

    from hbao_wgpu import Settings
    from hbao_wgpu.integrations.pygfx import HBAOPass

    cam = gfx.PerspectiveCamera(60, 4 / 3, depth_range=(0.1, 40))
    p = HBAOPass(cam, name, radius=0.5)
    assert p.settings == Settings.preset(name, radius=0.5, guard_band=0.0)
    with pytest.raises(ValueError, match="cannot use guard_band"):
        HBAOPass(cam, name, radius=0.5, guard_band=0.25)


# ---------------------------------------------------------------- 14: encode_ao and mip levels
def _corner(w=64, h=48):
    import trimesh

    from helpers import plane_mesh

    mesh = trimesh.util.concatenate(
        [plane_mesh((0, 1, 0), (0, 0, 0), 3.0), plane_mesh((0, 0, 1), (0, 0.5, -1.0), 1.0, u_hint=(0, 1, 0))]
    )
    return mesh, hb.Camera(eye=(0.3, 1.2, 2.5), target=(0, 0.2, -1), near=0.5, far=20, width=w, height=h)


def _read_level(device, tex, level):
    w, h = max(1, tex.width >> level), max(1, tex.height >> level)
    bpr = -(-w * 4 // 256) * 256
    raw = device.queue.read_texture({"texture": tex, "mip_level": level}, {"bytes_per_row": bpr}, (w, h, 1))
    return np.frombuffer(raw, np.float32).reshape(h, bpr // 4)[:, :w]


def test_encode_ao_mip_levels(renderer, monkeypatch):
    """An output texture of 2 mip levels passed the checks and failed inside wgpu after
    the passes were recorded; a valid mip-1 view was measured at mip 0 and refused
    ("got 128x96" for a 64x48 view), depth views too."""
    import wgpu

    TU = wgpu.TextureUsage
    d = renderer.device
    s = hb.Settings(radius=0.6, depth_encoding="linear")
    mesh, cam = _corner()
    depth = renderer.render(mesh, cam, s, intermediates=True).gbuffer[..., 3].copy()
    flat = d.create_texture(size=(64, 48, 1), format="r32float", usage=TU.TEXTURE_BINDING | TU.COPY_DST)
    d.queue.write_texture({"texture": flat}, depth, {"bytes_per_row": 64 * 4}, (64, 48, 1))
    ref_out = d.create_texture(size=(64, 48, 1), format="r32float", usage=TU.STORAGE_BINDING | TU.COPY_SRC)
    renderer.encode_ao(None, flat, cam, ref_out, settings=s, depth_kind="linear")
    ref = _read_level(d, ref_out, 0)
    assert ref.min() < 0.9

    # the depth at mip level 1 of a 128x96 texture, the AO into mip level 1 of another
    big = d.create_texture(
        size=(128, 96, 1), format="r32float", usage=TU.TEXTURE_BINDING | TU.COPY_DST, mip_level_count=2
    )
    d.queue.write_texture({"texture": big, "mip_level": 1}, depth, {"bytes_per_row": 64 * 4}, (64, 48, 1))
    out2 = d.create_texture(
        size=(128, 96, 1), format="r32float", usage=TU.STORAGE_BINDING | TU.COPY_SRC, mip_level_count=2
    )
    with monkeypatch.context() as m:
        m.setattr(renderer, "_begin", lambda *a, **k: pytest.fail("recorded before the check"))
        with pytest.raises(ValueError, match="out texture has 2 mip levels, and a storage binding writes one"):
            renderer.encode_ao(None, big.create_view(base_mip_level=1, mip_level_count=1), cam, out2, settings=s,
                               depth_kind="linear")  # fmt: skip
        with pytest.raises(ValueError, match="out view shows 2 mip levels"):
            renderer.encode_ao(None, flat, cam, out2.create_view(), settings=s, depth_kind="linear")
        with pytest.raises(ValueError, match=r"depth texture's size 64x48, got 128x96"):  # level 0 of out2
            renderer.encode_ao(None, flat, cam, out2.create_view(mip_level_count=1), settings=s, depth_kind="linear")
    depth_view = big.create_view(base_mip_level=1, mip_level_count=1)
    out_view = out2.create_view(base_mip_level=1, mip_level_count=1)
    renderer.encode_ao(None, depth_view, cam, out_view, settings=s, depth_kind="linear")
    np.testing.assert_array_equal(_read_level(d, out2, 1), ref)
    renderer.encode_ao(None, big.create_view(base_mip_level=1), cam, ref_out, settings=s, depth_kind="linear")
    np.testing.assert_array_equal(_read_level(d, ref_out, 0), ref)


# ---------------------------------------------------------------- batch: stops, resumes, loads
SIZE = 24
VIEWS = 2


def _meshes(root, n=2, seed=5):
    from hbao_wgpu.validation.scenes import generate_meshes

    root.mkdir(parents=True, exist_ok=True)
    return [str(p) for p in generate_meshes(root, n, seed=seed)]


def _run(inputs, out, renderer, **kw):
    from hbao_wgpu.batch import OrbitViews, run_batch

    views = OrbitViews(VIEWS, elevations=(30,))
    return run_batch(inputs, views, out, width=SIZE, height=SIZE, renderer=renderer, quiet=True, **kw)


def _slow_obj(path, faces=3_000_000):
    with open(path, "w") as fh:
        fh.write("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        fh.write("f 1 2 3\n" * faces)
    return str(path)


@pytest.mark.timing
def test_item_timeout_stops_the_load(renderer, tmp_path):
    """With --item-timeout 3 and three 1.5 GB bogus files all three items timed out, but
    their loads went on (7.8 GB at the peak, 85 s of wall time): now each load is
    stopped with its item, and nothing loads on after the run."""
    import resource
    import time

    root = tmp_path / "in"
    _meshes(root, 1)
    for k in range(3):
        _slow_obj(root / f"slow{k}.obj", 6_000_000)  # 48 MB: about 5 s of parsing each
    t0 = time.perf_counter()
    s = _run(str(root), tmp_path / "out", renderer, item_timeout_s=0.3)
    wall = time.perf_counter() - t0
    assert (s["ok"], s["failed"]) == (VIEWS, 3 * VIEWS)
    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    time.sleep(3.0)
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    busy = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    print(f"CPU after the run: {busy:.3f} s in 3 s")
    assert busy < 0.4, f"{busy:.2f} s of CPU in 3 s after the run: a load goes on"
    assert all("the load was stopped" in f["error"] for f in s["failed_items"])
    assert wall < 30


def test_resume_renders_a_damaged_output_again(renderer, tmp_path):
    """A gbuffer.npy replaced by random bytes of the same size was kept on resume (exit
    0); now its checksum in the manifest does not match and the item is rendered again."""
    from hbao_wgpu.batch import MANIFEST, read_manifest

    root = tmp_path / "in"
    _meshes(root, 1)
    out = tmp_path / "out"
    s = _run(str(root), out, renderer, npy=True, gbuffer=True)
    assert (s["ok"], s["rendered"]) == (VIEWS, VIEWS)
    recs = read_manifest(str(out / MANIFEST))
    rec = next(iter(recs.values()))
    assert set(rec["checksums"]) == {"png", "npy", "gbuffer"} and rec["checksums"]["png"].startswith("sha256:")
    g = out / rec["outputs"]["gbuffer"]
    good = g.read_bytes()
    g.write_bytes(np.random.default_rng(3).bytes(len(good)))
    s2 = _run(str(root), out, renderer, npy=True, gbuffer=True)
    assert (s2["skipped"], s2["rendered"], s2["ok"]) == (VIEWS - 1, 1, VIEWS)
    assert g.read_bytes() == good  # rendered again, bit for bit


def test_summary_is_written_on_a_full_disk(renderer, tmp_path, monkeypatch):
    """On a full disk the manifest stayed whole, but summary.json (the README says it
    is written) was not: the room reserved when the run started takes it now."""
    import errno
    import json

    import hbao_wgpu.files as files
    from hbao_wgpu.batch import MANIFEST, SUMMARY
    from hbao_wgpu.batch.manifest import SUMMARY_RESERVE

    root = tmp_path / "in"
    _meshes(root, 2)
    out = tmp_path / "out"
    real, writes = files._write_all, []

    def filling(fd, data):  # the disk fills up during the run; only the reserved room is left
        writes.append(fd)
        if len(writes) > 8 and (out / SUMMARY_RESERVE).exists():
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(files, "_write_all", filling)
    with pytest.raises(OSError, match="No space left"):
        _run(str(root), out, renderer, npy=True)
    s = json.loads((out / SUMMARY).read_text())
    assert s["error"] and "No space left" in s["error"] and 0 < s["ok"] < s["total"]
    assert not (out / SUMMARY_RESERVE).exists()
    assert (out / MANIFEST).read_text().endswith("\n")
    monkeypatch.setattr(files, "_write_all", real)  # space freed: the rerun completes the batch
    s2 = _run(str(root), out, renderer, npy=True)
    assert s2["ok"] == s2["total"] == 2 * VIEWS and s2["skipped"] == s["ok"]


FULL_DISK = r"""
set -e
mount -t tmpfs -o size={size} tmpfs "$OUT"
status=0
"$PY" -c 'import sys; from hbao_wgpu.cli import main; sys.exit(main(sys.argv[1:]))' \
    batch "$IN" --out "$OUT" --views 4 --width 24 --height 24 --npy --gbuffer --quiet 2> "$ERR1" || status=$?
echo "first $status"
test -s "$OUT/summary.json" && echo "summary there"
mount -o remount,size=16m "$OUT"
status=0
"$PY" -c 'import sys; from hbao_wgpu.cli import main; sys.exit(main(sys.argv[1:]))' \
    batch "$IN" --out "$OUT" --views 4 --width 24 --height 24 --npy --gbuffer --quiet 2> "$ERR2" || status=$?
echo "second $status"
cp "$OUT/summary.json" "$COPY"
"""


def test_a_real_full_disk_stops_with_a_summary_and_no_noise(renderer, tmp_path):
    """A batch on a small tmpfs (a user namespace's mount, where the system allows one):
    the run that fills it stops with an error naming the file, writes summary.json and
    prints no imageio "Exception ignored ... Errno 28" traceback; with room again the
    rerun completes the batch."""
    import json
    import shutil
    import subprocess
    import sys

    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1) to mount a small file system")
    probe = subprocess.run(["unshare", "-rm", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"no user namespaces here: {probe.stderr.decode().strip()}")
    root = tmp_path / "in"
    _meshes(root, 3)
    out = tmp_path / "out"
    out.mkdir()
    env = {
        **__import__("os").environ,
        "PY": sys.executable,
        "IN": str(root),
        "OUT": str(out),
        "ERR1": str(tmp_path / "err1"),
        "ERR2": str(tmp_path / "err2"),
        "COPY": str(tmp_path / "summary.json"),
    }
    script = FULL_DISK.format(size="200k")
    r = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, env=env, timeout=300)
    err1 = (tmp_path / "err1").read_text()
    assert "first 2" in r.stdout and "summary there" in r.stdout, (r.stdout, r.stderr, err1)
    assert "No space left on device" in err1 and "could not" in err1, err1
    assert "Exception ignored" not in err1 and "Traceback" not in err1, err1
    assert "second 0" in r.stdout, (r.stdout, (tmp_path / "err2").read_text())
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["ok"] == s["total"] == 12 and s["error"] is None


@pytest.mark.slow
def test_item_timeout_stops_the_load_on_dask_workers(renderer, tmp_path):
    """A Dask worker (a daemon process) loads through its own loader process too: a
    slow mesh's load is stopped, the others render."""
    distributed = pytest.importorskip("distributed")
    root = tmp_path / "in"
    _meshes(root, 1)
    _slow_obj(root / "slow.obj", 6_000_000)
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        s = _run(str(root), tmp_path / "out", None, item_timeout_s=0.5, dask=client)
    assert (s["ok"], s["failed"]) == (VIEWS, VIEWS)
    assert all("the load was stopped" in f["error"] and "slow.obj" in f["error"] for f in s["failed_items"])
