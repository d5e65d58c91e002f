"""A batch's contact sheets and index.html: the grid, paging, rebuilt on resume, off switch."""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
from html.parser import HTMLParser
from urllib.parse import unquote

import imageio.v3 as iio
import numpy as np

from hbao_wgpu.batch import INDEX, MANIFEST, SHEET, OrbitViews, plan, read_manifest, run_batch, view_specs
from hbao_wgpu.batch.planning import BatchConfig
from hbao_wgpu.batch.report import report_summary
from hbao_wgpu.batch.sheet import (
    BORDER,
    COLUMNS,
    GAP,
    PER_SHEET,
    PREVIEWS,
    cell_size,
    sheet_name,
    thumbnail,
    write_pictures,
)
from hbao_wgpu.files import write_png
from hbao_wgpu.validation.scenes import generate_meshes

SIZE = 24  # tiny images: a thumbnail is the image itself (no shrinking below THUMB)


class _Index(HTMLParser):
    """The rows of index.html: id -> (class, cell texts, hrefs)."""

    def __init__(self):
        super().__init__()
        self.rows: dict = {}
        self.hrefs: set = set()
        self._row = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr" and "id" in a:
            self._row = self.rows.setdefault(a["id"], {"class": a.get("class"), "text": [], "hrefs": []})
        elif tag in ("a", "img") and self._row is not None:
            self._row["hrefs"].append(unquote(a.get("href") or a.get("src")))
        if tag == "a":
            self.hrefs.add(unquote(a["href"]))

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = None

    def handle_data(self, data):
        if self._row is not None:
            self._row["text"].append(data)


def _index(out) -> _Index:
    p = _Index()
    p.feed((out / INDEX).read_text(encoding="utf-8"))
    return p


def _grid_shape(n: int, cell) -> tuple[int, int]:
    cols = min(COLUMNS, n)
    rows = -(-n // cols)
    return rows * cell[0] + (rows + 1) * GAP, cols * cell[1] + (cols + 1) * GAP


def _cell(sheet, i, cell):
    y, x = GAP + (i // COLUMNS) * (cell[0] + GAP), GAP + (i % COLUMNS) * (cell[1] + GAP)
    return sheet[y : y + cell[0], x : x + cell[1]]


# ------------------------------------------------------------------ no GPU
def test_cell_size_and_thumbnail_fit():
    assert cell_size(24, 24) == (24, 24)
    assert cell_size(256, 100) == (50, 128)  # halved: both sides <= 128
    assert cell_size(300, 129) == (43, 100)  # a third
    img = np.linspace(0, 1, 129 * 300).reshape(129, 300)
    t = thumbnail(img, (43, 100))
    assert t.shape == (43, 100)
    # Box averaging keeps the mean (the last, edge-padded, block aside: 129 = 43 * 3 exactly).
    assert abs(t.mean() - img.mean()) < 1e-12


def _fake_batch(out, n_items, width=SIZE, height=SIZE):
    """A plan of n_items (one view each) whose records say ok and whose PNGs are flat
    grey levels k / n_items, so each sheet cell tells which item it shows."""
    cfg = BatchConfig(str(out), width=width, height=height)
    jobs = plan([(f"/nowhere/m{k:03d}.ply", f"m{k:03d}.ply") for k in range(n_items)], view_specs(1), cfg)
    items = [it for j in jobs for it in j.items]
    final = {}
    for k, it in enumerate(items):
        digest = write_png(str(out / it.outputs["png"]), np.full((height, width), k / n_items), 8)
        final[it.id] = {"id": it.id, "mesh": it.mesh, "status": "ok", "key": it.key, "outputs": it.outputs}
        final[it.id]["checksums"] = {"png": f"sha256:{digest}"}  # what a resume verifies
    return items, final


def test_sheets_page_at_64_and_drop_stale_pages(tmp_path):
    n = PER_SHEET + 6
    items, final = _fake_batch(tmp_path, n)
    bad = items[3]
    (tmp_path / bad.outputs["png"]).write_bytes(b"\x89PNG not really")  # a PNG that cannot be read
    final[bad.id]["checksums"]["png"] = "sha256:" + hashlib.sha256(b"\x89PNG not really").hexdigest()
    names = write_pictures(str(tmp_path), items, final, SIZE, SIZE)
    assert names == [SHEET, sheet_name(1)] == ["contact_sheet.png", "contact_sheet_002.png"]
    cell = (SIZE, SIZE)
    first, second = (iio.imread(tmp_path / f) for f in names)
    assert first.shape == _grid_shape(PER_SHEET, cell) and second.shape == _grid_shape(n - 1 - PER_SHEET, cell)
    shown = [k for k in range(n) if k != 3]  # the unreadable image is left off
    for i, k in enumerate(shown):
        sheet, pos = (first, i) if i < PER_SHEET else (second, i - PER_SHEET)
        assert np.all(_cell(sheet, pos, cell) == round(k / n * 255)), (i, k)
    assert first[0, 0] == round(BORDER * 255)
    idx = _index(tmp_path)
    assert len(idx.rows) == n
    assert "image unreadable" in " ".join(idx.rows[bad.id]["text"])
    assert "contact_sheet_002.png, row 1, column 5" in " ".join(idx.rows[items[-1].id]["text"])
    # A later plan with fewer items: one sheet, the second page removed, not left stale.
    assert write_pictures(str(tmp_path), items[:5], final, SIZE, SIZE) == [SHEET]
    assert not (tmp_path / "contact_sheet_002.png").exists()
    assert iio.imread(tmp_path / SHEET).shape == _grid_shape(4, cell)


def test_large_images_are_shrunk_into_their_cells(tmp_path):
    items, final = _fake_batch(tmp_path, 3, width=192, height=80)
    assert write_pictures(str(tmp_path), items, final, 192, 80) == [SHEET]
    cell = cell_size(192, 80)
    assert cell == (40, 96)  # halved: 192 > THUMB
    sheet = iio.imread(tmp_path / SHEET)
    assert sheet.shape == _grid_shape(3, cell)
    for k in range(3):  # flat images: the box average is the grey level itself
        assert np.all(_cell(sheet, k, cell) == round(k / 3 * 255)), k
    assert 'width="96" height="40"' in (tmp_path / INDEX).read_text()


# ------------------------------------------------------------------ GPU
def _mesh_folder(root, n):
    d = root / "in"
    d.mkdir()
    paths = generate_meshes(d, n, seed=3)
    (d / "corrupt.ply").write_bytes(b"ply\nformat garbage 9.9\n\x00\x01")
    return d, paths


def _run(inputs, out, renderer, **kw):
    return run_batch(inputs, OrbitViews(2), out, width=SIZE, height=SIZE, renderer=renderer, quiet=True, **kw)


def test_sheet_and_index_of_a_batch_with_failures_and_resume(renderer, tmp_path):
    d, paths = _mesh_folder(tmp_path, 3)
    spare = tmp_path / "spare.ply"
    shutil.move(paths[2], spare)  # added later: the resumed run must show all items
    out = tmp_path / "out"
    s = _run(str(d), out, renderer)
    assert (s["ok"], s["failed"], s["contact_sheets"], s["index"]) == (4, 2, [SHEET], INDEX)
    shutil.move(spare, paths[2])
    s = _run(str(d), out, renderer)
    assert (s["ok"], s["failed"], s["rendered"]) == (6, 2, 4)  # the corrupt mesh is tried again
    recs = read_manifest(str(out / MANIFEST))
    ok = [r for r in recs.values() if r["status"] == "ok"]
    sheet = iio.imread(out / SHEET)
    assert sheet.dtype == np.uint8 and sheet.shape == _grid_shape(6, (SIZE, SIZE))
    ordered = sorted(ok, key=lambda r: (r["mesh_index"], r["view_index"]))  # plan order
    for i, r in enumerate(ordered):
        # 8-bit PNG at thumbnail factor 1: the cell is the item's shaded preview, bit for bit
        # (tests/integration/test_batch_previews.py checks the preview against the library).
        assert np.array_equal(_cell(sheet, i, (SIZE, SIZE)), iio.imread(out / PREVIEWS / f"{r['id']}.png")), r["id"]
    idx = _index(out)
    assert set(idx.rows) == set(recs)
    for r in ok:
        assert r["outputs"]["png"] in idx.hrefs and (out / r["outputs"]["png"]).is_file()
        assert idx.rows[r["id"]]["class"] == "ok"
    failed = [r for r in recs.values() if r["status"] == "failed"]
    assert len(failed) == 2
    for r in failed:
        row = idx.rows[r["id"]]
        assert row["class"] == "failed" and row["hrefs"] == []
        assert r["error"] in row["text"] and r["mesh"] in row["text"]
    assert json.loads((out / "summary.json").read_text())["contact_sheets"] == [SHEET]
    said = io.StringIO()
    assert report_summary(s, out=said, err=io.StringIO()) == 1  # two items failed
    assert f"pictures: {out / INDEX} (1 contact sheet(s))" in said.getvalue()


def test_contact_sheet_off(renderer, tmp_path):
    d, _ = _mesh_folder(tmp_path, 1)
    out = tmp_path / "out"
    s = _run(str(d), out, renderer, contact_sheet=False)
    assert s["ok"] == 2 and (s["contact_sheets"], s["index"]) == ([], None)
    assert not (out / SHEET).exists() and not (out / INDEX).exists()
    said = io.StringIO()
    assert report_summary(s, out=said, err=io.StringIO()) == 1 and "batch: 4 items" in said.getvalue()  # corrupt.ply
    assert "pictures" not in said.getvalue()
    assert sorted(f for f in os.listdir(out) if not f.startswith(".")) == sorted(  # .batch.lock aside
        [
            MANIFEST,
            "summary.json",
            *(r["outputs"]["png"] for r in read_manifest(str(out / MANIFEST)).values() if r["outputs"]),
        ]
    )


def test_cli_no_contact_sheet_flag(renderer, tmp_path):
    """`hbao-wgpu batch --no-contact-sheet` writes the items and no sheet or index."""
    from hbao_wgpu.cli import main
    from hbao_wgpu.validation.scenes import generate_meshes

    meshes = tmp_path / "m"
    generate_meshes(meshes, 1, seed=2)
    out = tmp_path / "out"
    rc = main(
        [
            "batch",
            str(meshes),
            "--out",
            str(out),
            "--views",
            "1",
            "--width",
            "16",
            "--height",
            "16",
            "--no-contact-sheet",
            "--quiet",
        ]
    )
    assert rc == 0
    assert list(out.glob("*.png")) and not (out / SHEET).exists() and not (out / INDEX).exists()
