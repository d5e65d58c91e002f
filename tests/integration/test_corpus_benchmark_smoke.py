"""benchmarks/corpus_accuracy.py --quick: finishes, writes the JSON, picture and tables
it promises into a temporary folder, scores every setting against the truth, and
leaves the committed results alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = [
    ROOT / "benchmarks" / "results" / "corpus_accuracy.json",
    ROOT / "docs" / "img" / "corpus_pareto.png",
    ROOT / "docs" / "accuracy-corpus.md",
]


def _snapshot():
    return {p: p.read_bytes() if p.exists() else None for p in COMMITTED}


@pytest.mark.gpu
@pytest.mark.slow
def test_corpus_accuracy_quick_run():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_RUNTIME_DIR": "/tmp"}
    before = _snapshot()
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "corpus_accuracy.py"), "--quick"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    # A quick run takes about 12 s on lavapipe with 2 cores (imports, device, 2 models at
    # 64 x 64); the full run takes most of an hour, so 60 s still catches a --quick that
    # fell back to the full plan.
    assert elapsed < 60, f"--quick took {elapsed:.1f} s"
    assert _snapshot() == before, "a --quick run changed the committed results"
    written = Path(next(line for line in proc.stdout.splitlines() if line.startswith("wrote ")).removeprefix("wrote "))
    doc = json.loads(written.read_text())
    assert (written.parent / "corpus_pareto.png").stat().st_size > 0
    assert "<!-- table:corpus -->" in (written.parent / "accuracy-corpus.md").read_text()
    rows = doc["rows"]
    assert {r["model"] for r in rows} == {"plate_holes", "idler_riser"}
    assert {r["estimator"] for r in rows} == {"hbao", "gtao"}
    assert {r["split"] for r in rows} == {"tuning", "heldout"}
    for r in rows:
        assert r["hit_pixels"] > 0 and 0 <= r["mae"] <= 1 and abs(r["bias"]) <= r["mae"] + 1e-12
        assert r["layers_used"] == (r["layers"] if r["layers"] != "auto" else r["layers_used"]) in (1, 2)
    assert {r["layers_used"] for r in rows if r["layers"] == 2} == {2}
    assert set(doc["checks"]) == {"heldout", "tuning"} and "64" in doc["checks"]["heldout"]
    assert any(s["kind"] == "all" for s in doc["summary"]) and any(s["kind"] == "cad" for s in doc["summary"])


def test_layer2_study_probe_replays_the_committed_auto_rows(tmp_path):
    """--layer2-study probe (no device: the committed rows only) writes, per split,
    threshold and estimator, how far 'auto' lands above the better layer count: never
    below it (the pick is one of the two), and a threshold above every share picks one
    layer everywhere, which loses on the corpus (two layers help on most images)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    before = _snapshot()
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "corpus_accuracy.py"), "--layer2-study", "probe"]
        + ["--out-dir", str(tmp_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _snapshot() == before
    probe = json.loads((tmp_path / "corpus_layer2_study.json").read_text())["probe"]
    assert set(probe) == {"tuning", "heldout"}
    for rows in probe.values():
        assert {r["estimator"] for r in rows} == {"hbao", "gtao"}
        assert all(r["cases"] > 0 and r["mean_excess"] >= 0 for r in rows)
        never = {r["estimator"]: r["mean_excess"] for r in rows if r["share"] > 1}
        lowest = {e: min(r["mean_excess"] for r in rows if r["estimator"] == e) for e in never}
        assert all(never[e] > lowest[e] for e in never)


def test_ladder_check_skips_only_presets_that_coincide():
    """The ladder criterion asks 5 % of each step up except between presets that march the
    same settings at that size (from 1024 px ultra is high); a step that differs only by a
    small gain still fails it."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import corpus_accuracy as ca
    finally:
        sys.path.pop(0)
    steps = list(zip(ca.PRESET_NAMES, ca.PRESET_NAMES[1:], strict=False))
    assert [ca.same_rung(a, b, "1080p") for a, b in steps] == [False, False, True]
    assert not any(ca.same_rung(a, b, z) for a, b in steps for z in ("256", "512"))
    rows = []
    for size in ("512", "1080p"):
        for p, mae in zip(ca.PRESET_NAMES, (0.010, 0.008, 0.006, 0.0059), strict=True):
            for est in ca.ESTIMATORS:
                rows.append(dict(split="heldout", size=size, estimator=est, setting=ca.own(p), mae=mae, bias=0.0,
                                 model="m", camera="c", kind="k"))  # fmt: skip
    got = ca.checks(rows, "heldout")
    assert got["1080p"]["ladder"]["holds"] and not got["512"]["ladder"]["holds"]
