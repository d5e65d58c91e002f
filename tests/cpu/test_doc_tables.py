"""The generated tables of the docs are the ones benchmarks/results/*.json and
hbao_wgpu.Settings give (benchmarks/tables.py): a results file rerun, or a setting
changed, without regenerating its table fails here."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _tables():
    spec = importlib.util.spec_from_file_location("doc_tables", ROOT / "benchmarks" / "tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_tables_are_current():
    t = _tables()
    for doc, path in t.DOCS.items():
        text = path.read_text()
        assert t.render_doc(text, doc) == text, f"{path}: run python benchmarks/tables.py"


def test_every_table_has_its_markers_and_figures():
    """Each table is in its doc, between its markers, and holds numbers (not an empty region)."""
    t = _tables()
    for name, (doc, make) in t.TABLES.items():
        text = t.DOCS[doc].read_text()
        body = text.split(f"<!-- table:{name} -->\n", 1)[1].split(f"<!-- /table:{name} -->", 1)[0]
        assert body == make() + "\n"
        assert "| --- |" in body and any(c.isdigit() for c in body)
        if name != "settings":
            assert "not a GPU" in body  # every measured figure says where it was measured


def test_a_stale_table_is_rewritten_and_missing_markers_are_an_error():
    t = _tables()
    names = [n for n, (doc, _) in t.TABLES.items() if doc == "performance"]
    stale = "".join(f"text {n}\n<!-- table:{n} -->\n| old |\n<!-- /table:{n} -->\n" for n in names) + "end\n"
    new = t.render_doc(stale, "performance")
    assert "| old |" not in new and new.endswith("end\n")
    for n in names:
        assert f"text {n}\n<!-- table:{n} -->\n{t.TABLES[n][1]()}\n<!-- /table:{n} -->" in new
    with pytest.raises(ValueError, match="markers"):
        t.render_doc(stale.replace(f"<!-- /table:{names[0]} -->", ""), "performance")
