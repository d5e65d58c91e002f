"""A batch's pictures: contact sheets of the AO images and a static index page.

Rebuilt from the manifest at the end of each run that is not interrupted (so a
resumed batch's sheets show every item of its plan, not only this run's):

- ``contact_sheet.png`` (then ``contact_sheet_002.png``, ...): a grid of at most
  `PER_SHEET` thumbnails (`COLUMNS` a row), one per complete item in plan order,
  each fitted in a cell of at most `THUMB` pixels a side, `GAP` pixels of `BORDER`
  grey between cells.  Every item gets a cell somewhere: more items make more
  sheets, so a sheet's memory and size are bounded whatever the batch's size.
- ``index.html``: every planned item with its thumbnail (its PNG), id, mesh, view,
  status, its files, its flags and, for a failed item, its error.

A thumbnail shows the object shaded (AO times the light of `render --shade`), so an
object in a white, unoccluded frame can be told from an empty frame: each item's
preview is made from its G-buffer when it is rendered and kept in ``.previews/``
(`preview`); an item without one (rendered before previews existed) shows its AO.
Each rendered item's record also carries `picture_facts`: the share of the frame its
object covers, the share of that which is occluded, and its flags — ``FLAG_EMPTY``
when the object is out of frame, ``FLAG_OPEN`` when it shows no occlusion at all —
which the summary counts and the index marks.

Both are written atomically (`files`); an image that cannot be read back is left
off the sheet and marked so in the index.
"""

from __future__ import annotations

import html
import math
import os
import re
from collections import Counter
from urllib.parse import quote

import numpy as np

from ..files import naming, write_png
from .manifest import item_complete, write_named

SHEET = "contact_sheet.png"
INDEX = "index.html"
PER_SHEET = 64
COLUMNS = 8
THUMB = 128
GAP = 2
BORDER = 0.25  # darker than unoccluded AO (1.0), so white cells stay apart

PREVIEWS = ".previews"  # the shaded thumbnails, <id>.png each
#: An item whose object covers less than this share of its frame is out of frame
#: (one pixel in a thousand: a sliver at the border of a view that missed it).
MIN_COVERED = 1e-3
#: A surface pixel whose AO is below this shows occlusion; open surfaces read 1.0 exactly
#: (nothing within R), and the blur spreads real occlusion well below it.
OCCLUDED_AO = 0.98
#: An item with fewer of its surface pixels occluded than this share shows no occlusion.
MIN_OCCLUDED = 1e-3
FLAG_EMPTY = "object out of frame"
FLAG_OPEN = "no occlusion"

_EXTRA_SHEET = re.compile(r"contact_sheet_(\d{3,})\.png$")  # never an item's output: those end in _vNNN.*


def sheet_name(k: int) -> str:
    """The file name of sheet `k` (0-based)."""
    return SHEET if k == 0 else f"contact_sheet_{k + 1:03d}.png"


def cell_size(width: int, height: int) -> tuple[int, int]:
    """(rows, columns) of a thumbnail of a width x height image: shrunk by the least
    integer factor that brings both sides to at most THUMB."""
    f = max(1, math.ceil(max(width, height) / THUMB))
    return math.ceil(height / f), math.ceil(width / f)


def thumbnail(img: np.ndarray, cell: tuple[int, int]) -> np.ndarray:
    """`img` (H, W) shrunk by box averaging, by the least integer factor that fits it in `cell`."""
    ch, cw = cell
    h, w = img.shape
    f = max(1, math.ceil(h / ch), math.ceil(w / cw))
    hh, ww = math.ceil(h / f) * f, math.ceil(w / f) * f
    padded = np.pad(img, ((0, hh - h), (0, ww - w)), mode="edge")
    return padded.reshape(hh // f, f, ww // f, f).mean(axis=(1, 3))


def compose(images: list, cell: tuple[int, int]) -> np.ndarray:
    """One sheet: the images' thumbnails in rows of COLUMNS, each top-left in its cell."""
    ch, cw = cell
    cols = min(COLUMNS, len(images))
    rows = math.ceil(len(images) / cols)
    sheet = np.full((rows * ch + (rows + 1) * GAP, cols * cw + (cols + 1) * GAP), BORDER, np.float32)
    for i, img in enumerate(images):
        t = thumbnail(img, cell)
        y, x = GAP + (i // cols) * (ch + GAP), GAP + (i % cols) * (cw + GAP)
        sheet[y : y + t.shape[0], x : x + t.shape[1]] = t
    return sheet


def picture_facts(ao: np.ndarray, gbuffer: np.ndarray) -> dict:
    """{"covered": share of the frame with a surface (a non-zero G-buffer normal),
    "occluded": share of those pixels with AO below OCCLUDED_AO, "flags": [...]}."""
    surface = np.any(np.asarray(gbuffer)[..., :3] != 0, axis=-1)
    covered = float(surface.mean())
    occluded = float((np.asarray(ao)[surface] < OCCLUDED_AO).mean()) if surface.any() else 0.0
    flags = [FLAG_EMPTY] if covered < MIN_COVERED else [FLAG_OPEN] if occluded < MIN_OCCLUDED else []
    return {"covered": covered, "occluded": occluded, "flags": flags}


def preview(ao: np.ndarray, gbuffer: np.ndarray, width: int, height: int) -> np.ndarray:
    """The item's thumbnail for the sheets: AO times the `render --shade` light, shrunk to its cell."""
    from ..shade import shade

    return thumbnail(shade(ao, gbuffer), cell_size(width, height))


def preview_path(out_dir: str, item_id: str) -> str:
    return os.path.join(out_dir, PREVIEWS, item_id + ".png")


def read_ao(path: str) -> np.ndarray:
    """An item's AO (H, W) in [0, 1] from its PNG (8 or 16 bit) or .npy."""
    if path.endswith(".npy"):
        a = np.load(path, allow_pickle=False)
        a = np.nan_to_num(np.asarray(a, np.float64), nan=0.0)
    else:
        import imageio.v3 as iio

        a = iio.imread(path, plugin="pillow")  # the plugin write_png's files are made with
        a = a / float(np.iinfo(a.dtype).max) if a.dtype.kind in "ui" else np.asarray(a, np.float64)
    if a.ndim == 3:
        a = a[..., 0]
    if a.ndim != 2 or 0 in a.shape:
        raise ValueError(f"{path} is not a grey image (shape {a.shape})")
    return np.clip(a, 0.0, 1.0)


def _picture_file(item) -> str | None:
    return item.outputs.get("png") or item.outputs.get("npy")


def _status(item, rec, out_dir) -> str:
    if rec is None:
        return "not rendered"
    if rec.get("status") != "ok":
        return "failed"
    return "ok" if item_complete(item, rec, out_dir) else "files missing"


def write_sheets(out_dir: str, items: list, status: dict, cell: tuple[int, int]) -> tuple[list, dict]:
    """(sheet names, item id -> where its thumbnail is or why it is not): the sheets
    written, one PER_SHEET slice of the complete items at a time (so at most one
    sheet's thumbnails are in memory), and sheets left by an earlier, larger run removed."""
    where: dict = {}
    shown = [(it, f) for it in items if status[it.id] == "ok" and (f := _picture_file(it))]
    names: list = []
    batch: list = []
    for it, f in shown:
        pv = preview_path(out_dir, it.id)
        try:
            # Shrunk at once: a sheet holds PER_SHEET thumbnails, never PER_SHEET full images.
            img = read_ao(pv) if os.path.isfile(pv) else read_ao(os.path.join(out_dir, f))
            batch.append((it, thumbnail(img, cell)))
        except Exception as e:  # a file changed behind the manifest's back: left off the sheet
            where[it.id] = f"image unreadable ({type(e).__name__})"
        if len(batch) == PER_SHEET:
            names.append(_write_sheet(out_dir, sheet_name(len(names)), batch, cell, where))
            batch = []
    if batch:
        names.append(_write_sheet(out_dir, sheet_name(len(names)), batch, cell, where))
    for f in os.listdir(out_dir):
        m = _EXTRA_SHEET.match(f)
        if m and int(m.group(1)) > len(names):
            os.remove(os.path.join(out_dir, f))
    if not names and os.path.exists(os.path.join(out_dir, SHEET)):
        os.remove(os.path.join(out_dir, SHEET))  # no picture left to show: no stale sheet either
    return names, where


def _write_sheet(out_dir, name, batch, cell, where) -> str:
    path = os.path.join(out_dir, name)
    try:
        write_png(path, compose([a for _, a in batch], cell), 8)
    except OSError as e:
        raise naming(path, e) from e
    for i, (it, _) in enumerate(batch):
        where[it.id] = f"{name}, row {i // COLUMNS + 1}, column {i % COLUMNS + 1}"
    return name


def _link(name: str) -> str:
    return f'<a href="{html.escape(quote(name))}">{html.escape(name)}</a>'


def _view_text(rec: dict | None, item) -> str:
    """The camera of a record: where it is and its projection (a record written before
    cameras had intrinsics or ortho holds neither: a fov perspective;
    test_cameras.py::test_batch_records_the_projection)."""
    v = (rec or {}).get("view")
    if not v:
        return ", ".join(f"{k} {val}" for k, val in item.view.items())
    f = lambda xs: ", ".join(f"{c:.3g}" for c in xs)
    where = f"eye ({f(v['eye'])}), target ({f(v['target'])})"
    if v.get("ortho"):
        return f"{where}, orthographic, half extents {v['ortho'][0]:.3g} x {v['ortho'][1]:.3g}"
    if v.get("intrinsics"):
        return f"{where}, perspective, intrinsics fx, fy, cx, cy ({f(v['intrinsics'])}) px"
    return f"{where}, perspective, fov {v['fov_y_deg']:.3g} deg"


def item_flags(rec: dict | None, status: str) -> list:
    """The flags of a complete item's record (picture_facts), [] for others."""
    return list(((rec or {}).get("picture") or {}).get("flags") or []) if status == "ok" else []


def flagged_items(items: list, final: dict, out_dir: str) -> list:
    """[{"id", "mesh", "flags"}] of the complete items whose pictures are flagged, in plan order."""
    out = []
    for it in items:
        rec = final.get(it.id)
        flags = item_flags(rec, _status(it, rec, out_dir))
        if flags:
            out.append({"id": it.id, "mesh": it.mesh, "flags": flags})
    return out


def _row(item, rec, status: str, cell, where) -> str:
    flags = item_flags(rec, status)
    png = item.outputs.get("png") if status == "ok" else None
    pic = (
        f'<a href="{html.escape(quote(png))}"><img src="{html.escape(quote(png))}" width="{cell[1]}" '
        f'height="{cell[0]}" loading="lazy" alt="{html.escape(item.id)}"></a>'
        if png
        else ""
    )
    files = " ".join(_link(f) for f in item.outputs.values()) if status == "ok" else ""
    cells = [
        pic,
        html.escape(item.id),
        html.escape(str(item.mesh)),
        html.escape(_view_text(rec, item)),
        html.escape(status),
        files,
        html.escape(where.get(item.id, "")),
        html.escape(", ".join(flags)),
        html.escape(str((rec or {}).get("error") or "")),
    ]
    css = status.replace(" ", "-") + (" flagged" if flags else "")
    return f'<tr class="{css}" id="{html.escape(item.id)}">' + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"


_HEAD = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>hbao-wgpu batch: {title}</title>
<style>body{{font-family:sans-serif}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:2px 6px;vertical-align:top;text-align:left}}
tr.failed{{background:#fdd}} tr.files-missing,tr.not-rendered{{background:#ffd}}
tr.flagged{{background:#def}}</style></head>
<body><h1>hbao-wgpu batch: {title}</h1>
"""
_COLUMNS = ("picture", "id", "mesh", "view", "status", "files", "contact sheet", "flags", "error")


def write_index(out_dir: str, items: list, final: dict, status: dict, cell, sheets: list, where: dict) -> None:
    """index.html: one table row per planned item, failed ones with their error."""
    rows = [_row(it, final.get(it.id), status[it.id], cell, where) for it in items]
    counts = Counter(status[it.id] for it in items)
    tally = ", ".join(f"{n} {s}" for s, n in counts.items())
    flags = Counter(f for it in items for f in item_flags(final.get(it.id), status[it.id]))
    flagged = "; flagged: " + ", ".join(f"{n} {f}" for f, n in flags.items()) if flags else ""
    parts = [
        _HEAD.format(title=html.escape(os.path.basename(os.path.abspath(out_dir)))),
        f"<p>{len(items)} items: {html.escape(tally + flagged)}.</p>",
        "<p>Contact sheets: " + (", ".join(_link(s) for s in sheets) or "none") + ".</p>",
        "<table><tr>" + "".join(f"<th>{c}</th>" for c in _COLUMNS) + "</tr>",
        *rows,
        "</table></body></html>\n",
    ]
    write_named(os.path.join(out_dir, INDEX), "\n".join(parts))


def write_pictures(out_dir: str, items: list, final: dict, width: int, height: int) -> list:
    """The contact sheets and index.html of a batch's plan `items` and its records
    `final` (id -> record); returns the sheets' names.  An OSError names the file."""
    cell = cell_size(width, height)
    status = {it.id: _status(it, final.get(it.id), out_dir) for it in items}
    sheets, where = write_sheets(out_dir, items, status, cell)
    write_index(out_dir, items, final, status, cell, sheets, where)
    return sheets
