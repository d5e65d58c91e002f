"""The tables of docs/performance.md, generated from benchmarks/results/*.json.

    python benchmarks/tables.py           # rewrite the tables in the docs
    python benchmarks/tables.py --check   # exit 1 if a committed table is not current

Each table sits in its doc between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->``;
everything outside the markers is left as it is.  tests/cpu/test_doc_tables.py runs
the check, so a results file rerun without regenerating the tables fails the tests.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
DOCS = {"performance": ROOT / "docs" / "performance.md"}


def _load(name: str) -> dict:
    with open(RESULTS / name) as f:
        return json.load(f)


def _machine(d: dict) -> str:
    """One line naming where and how a results file was measured."""
    a = d.get("adapter")
    device = a.get("device") if isinstance(a, dict) else str(a)
    load = d.get("load_average_start") or d.get("load_average")
    load_text = f", load average {load[0]:.1f} at the start" if load else ""
    when = f", {d['date']}" if d.get("date") else ""
    where = f"{device} (lavapipe, a CPU Vulkan driver, not a GPU)"
    return f"*Measured on {where}, {d.get('reads')} reads{load_text}{when}.*"


def _size(w: int, h: int) -> str:
    return f"{w}×{h}"


def pass_times() -> str:
    """GPU ms per pass and the whole call's wall time, from pass_times.json."""
    d = _load("pass_times.json")
    head = (
        "| size | G-buffer (+ view z) | downsample | HBAO | blur (one kernel per axis) | upsample "
        "| whole call (wall, incl. read-back) |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    rows = []
    for r in d["results"]:
        cells = [f"{r[f'{p}_ms_median']:.1f} ms" for p in ("gbuffer", "downsample", "hbao", "blur", "upsample")]
        rows.append(f"| {_size(r['width'], r['height'])} | " + " | ".join(cells) + f" | {r['wall_ms_median']:.0f} ms |")
    runs = d["results"][0]["runs"]
    return "\n".join([head, *rows, "", f"{_machine(d)} Medians of {runs} runs; `python benchmarks/pass_times.py`."])


def preset_times() -> str:
    """The HBAO pass / the whole call for every preset at every resolution, from preset_times.json."""
    d = _load("preset_times.json")
    cells: dict = {}
    layers: dict = {}
    for r in d["results"]:
        setting, res = r["setting"].split("/")
        cells.setdefault(setting, {})[res] = f"{r['passes_ms']['hbao']['median']:.0f} / {r['wall_ms']['median']:.0f} ms"
        layers[setting] = r["layers"]
    size = d["results"][0]["size"]
    head = "| setting (layers on the demo) | full | half | quarter |\n| --- | ---: | ---: | ---: |"
    rows = [
        f"| {s} ({layers[s]}) | " + " | ".join(c.get(k, "") for k in ("full", "half", "quarter")) + " |"
        for s, c in cells.items()
    ]
    n = d["results"][0]["wall_ms"]["n"]
    tail = f"{_machine(d)} {size}, medians of {n}; `python benchmarks/preset_times.py`."
    return "\n".join([head, *rows, "", tail])


def tiles_ab() -> str:
    """Tile lists off -> on per scene, from tiles_ab.json."""
    d = _load("tiles_ab.json")
    head = (
        "| scene | covered | HBAO pass | blur | upsample | all passes | wall |\n"
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    rows = []
    for name, r in d["rows"].items():
        passes = ("hbao_ms", "blur_ms", "upsample_ms")
        ms = [f"{r['off'][k]['median']:.1f} → {r['on'][k]['median']:.1f} ms" for k in passes]
        ratios = [f"{r['ratio_on_off'][k]:.2f}×" for k in ("gpu_total", "wall")]
        rows.append(f"| {name} | {r['covered']:.2f} | " + " | ".join(ms + ratios) + " |")
    w, h = d["size"]
    how = f"{_size(w, h)}, {d['settings']}, medians of {d['runs']} interleaved runs"
    tail = f"{_machine(d)} {how}; `python benchmarks/tiles_ab.py`."
    return "\n".join([head, *rows, "", tail])


def startup() -> str:
    """Where a fresh process's first seconds go, from startup.json."""
    d = _load("startup.json")
    sec = {k: v["median"] for k, v in d["seconds"].items()}
    first_extra = sec["first_render"] - sec["second_render"]
    rows = [
        ("importing the CLI and wgpu", sec["import"]),
        ("creating the device (adapter, device, layouts)", sec["device"]),
        ("loading and framing the scene", sec["scene"]),
        ("first render", sec["first_render"]),
        ("… of which in wgpu's shader and pipeline creation calls", sec["compile_in_first"]),
        ("… of which beyond a warm render (compilation, first dispatch)", first_extra),
        ("a second, identical render", sec["second_render"]),
    ]
    head = "| step | seconds |\n| --- | ---: |"
    body = [f"| {what} | {s:.2f} |" for what, s in rows]
    w, h = d["size"]
    how = f"the demo scene at {_size(w, h)}, {d['pipelines']} pipelines, medians of {d['runs']} fresh processes"
    return "\n".join([head, *body, "", f"{_machine(d)} {how}; `{d['command'].strip()}`."])


#: table name -> (the doc it is in, the function that makes it)
TABLES = {
    "pass_times": ("performance", pass_times),
    "preset_times": ("performance", preset_times),
    "tiles_ab": ("performance", tiles_ab),
    "startup": ("performance", startup),
}


def render_doc(text: str, doc: str) -> str:
    """`text` with every table of `doc` regenerated between its markers; a table
    whose markers are missing is a ValueError (a doc must not lose a table silently)."""
    for name, (where, make) in TABLES.items():
        if where != doc:
            continue
        pattern = re.compile(rf"(<!-- table:{name} -->\n).*?(<!-- /table:{name} -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"docs/{doc}.md has no '<!-- table:{name} -->' ... '<!-- /table:{name} -->' markers")
        body = make()
        text = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the committed tables are current")
    args = ap.parse_args(argv)
    stale = []
    for doc, path in DOCS.items():
        old = path.read_text()
        new = render_doc(old, doc)
        if new != old:
            stale.append(str(path.relative_to(ROOT)))
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print(f"stale tables in {', '.join(stale)}: run python benchmarks/tables.py", file=sys.stderr)
        return 1
    print(("rewrote " + ", ".join(stale)) if stale and not args.check else "tables are current")
    return 0


if __name__ == "__main__":
    sys.exit(main())
