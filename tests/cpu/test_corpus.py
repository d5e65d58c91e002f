"""The accuracy corpus's manifest (benchmarks/corpus/corpus.json) holds what the
benchmark relies on: every model's file is there and loads, every source has a
licence that allows redistribution, the tuning / held-out split is fixed and
disjoint with every kind on both sides where it has two models, cameras and radii
are valid, and the committed files stay within the size budget."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import trimesh

from hbao_wgpu import Camera

CORPUS = Path(__file__).resolve().parents[2] / "benchmarks" / "corpus"
DOC = json.loads((CORPUS / "corpus.json").read_text())
MODELS = DOC["models"]
BUDGET_MB = 25.0  # the budget for the whole corpus (#25)
KINDS = {"scan", "cad", "thin", "vehicle", "room", "clutter"}
# Licences whose terms allow redistributing the files (some forbid commercial use; the
# corpus is for benchmarks only)
REDISTRIBUTABLE = ("CC-BY-4.0", "CC-BY-3.0", "CC-BY-NC-3.0", "public domain", "MIT", "Stanford 3D Scanning")


def test_enough_models_of_every_kind():
    assert len(MODELS) >= 15
    kinds = Counter(m["kind"] for m in MODELS)
    assert set(kinds) == KINDS, kinds
    assert len({m["name"] for m in MODELS}) == len(MODELS)


def test_split_is_fixed_and_disjoint():
    splits = {m["name"]: m["split"] for m in MODELS}
    assert set(splits.values()) == {"tuning", "heldout"}
    for kind in KINDS:
        sides = {m["split"] for m in MODELS if m["kind"] == kind}
        assert sides == {"tuning", "heldout"}, f"{kind} is only on {sides}"
    # a source part used in one side's scenes is never in the other's
    parts = {side: {s["part"] for m in MODELS if m["split"] == side for s in m["sources"]} for side in splits.values()}
    assert not parts["tuning"] & parts["heldout"]


@pytest.mark.parametrize("model", MODELS, ids=[m["name"] for m in MODELS])
def test_model_file_loads_and_matches_the_manifest(model):
    mesh = trimesh.load(CORPUS / model["file"], force="mesh", process=False)
    assert len(mesh.faces) == model["faces"]
    assert np.isfinite(mesh.vertices).all()
    assert mesh.bounds[0][1] >= -1e-6  # everything stands on y = 0 or above
    assert 0 < model["radius"] < 1  # a radius in bounding radii of the object
    names = [c["name"] for c in model["cameras"]]
    assert names == ["closeup", "framing", "grazing"]
    for c in model["cameras"]:
        Camera(eye=c["eye"], target=c["target"], fov_y_deg=c["fov_y_deg"], near=DOC["near"], far=DOC["far"])


@pytest.mark.parametrize("model", MODELS, ids=[m["name"] for m in MODELS])
def test_sources_and_licences_are_recorded(model):
    assert model["sources"]
    for s in model["sources"]:
        assert s["repository"].count("/") == 1 and len(s["commit"]) == 40 and s["path"] and s["author"]
        assert s["licence"].startswith(REDISTRIBUTABLE), s["licence"]


def test_size_budget():
    total = sum(p.stat().st_size for p in CORPUS.iterdir() if p.is_file())
    assert total / 1e6 <= BUDGET_MB, f"the corpus holds {total / 1e6:.1f} MB"
