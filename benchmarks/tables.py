"""The generated tables of the docs: docs/performance.md's and the presets tables (README,
docs/accuracy.md) from benchmarks/results/*.json, the README's settings table from
hbao_wgpu.Settings.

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
DOCS = {
    "performance": ROOT / "docs" / "performance.md",
    "accuracy": ROOT / "docs" / "accuracy.md",
    "readme": ROOT / "README.md",
}


def _load(name: str) -> dict:
    with open(RESULTS / name) as f:
        return json.load(f)


def _machine(d: dict, reads: bool = True) -> str:
    """One line naming where and how a results file was measured (reads: name the kind
    of texture reads, when the file has one kind for all its rows)."""
    a = d.get("adapter")
    device = a.get("device") if isinstance(a, dict) else str(a)
    load = d.get("load_average_start") or d.get("load_average")
    load_text = f", load average {load[0]:.1f} at the start" if load else ""
    when = f", {d['date']}" if d.get("date") else ""
    where = f"{device} (lavapipe, a CPU Vulkan driver, not a GPU)"
    reads_text = f", {d['reads']} reads" if reads and d.get("reads") else ""
    return f"*Measured on {where}{reads_text}{load_text}{when}.*"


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
    return "\n".join([head, *rows, "", f"{_machine(d)} Medians of {runs} runs; `python benchmarks/times.py passes`."])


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
    tail = f"{_machine(d)} {size}, medians of {n}; `python benchmarks/times.py presets`."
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
    tail = f"{_machine(d)} {how}; `python benchmarks/shader_ab.py tiles`."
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
    return "\n".join([head, *body, "", f"{_machine(d)} {how}; `python benchmarks/call_overhead.py startup`."])


def call_overhead() -> str:
    """One call's wall time split into the GPU passes and the Python around them, from call_overhead.json."""
    d = _load("call_overhead.json")
    head = (
        "| size | wall | GPU passes | Python before submission | copying the AO out | assembling "
        "| the rest (waiting and mapping beyond the GPU time) |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    rows = []
    for r in d["results"]:
        m = r["median_ms"]
        rest = m["not_gpu"] - m["python_submit"] - m["copy_out"] - m["assemble"]
        cells = [m["wall"], m["gpu_passes"], m["python_submit"], m["copy_out"], m["assemble"], rest]
        rows.append(f"| {_size(r['width'], r['height'])} | " + " | ".join(f"{c:.1f} ms" for c in cells) + " |")
    runs = d["results"][0]["runs"]
    tail = f"{_machine(d['run'])} Demo scene, default settings, medians of {runs}; `{d['run']['command']}`."
    return "\n".join([head, *rows, "", tail])


def gather_ceiling() -> str:
    """The HBAO pass's time over its loads alone, per setting, kind of read and size, from gather_ceiling.json."""
    d = _load("gather_ceiling.json")
    cols = [(reads, size) for size in ("512x512", "1920x1080") for reads in ("sampled", "storage")]
    cells: dict = {}
    for r in d["results"]:
        q = r["ratio_quartiles"]
        cells.setdefault(r["setting"], {})[(r["reads"], r["size"])] = f"{r['ratio_median']:.2f} ({q[0]:.2f}–{q[2]:.2f})"
    head = "| setting | " + " | ".join(f"{reads}, {size}" for reads, size in cols) + " |"
    head += "\n| --- |" + " ---: |" * len(cols)
    rows = [f"| {name} | " + " | ".join(c.get(k, "") for k in cols) + " |" for name, c in cells.items()]
    tail = (
        f"{_machine(d, reads=False)} Medians of the per-run ratios (quartiles), one layer, each setting at its own "
        f"AO resolution; `{d['command']}`."
    )
    return "\n".join([head, *rows, "", tail])


def depth_mips_ab() -> str:
    """HBAO + MIP chain with the chain off and on, per preset, from depth_mips_ab.json."""
    d = _load("depth_mips_ab.json")
    head = "| setting | HBAO (+ chain), off → on | ratio | whole call, off → on | ratio |"
    head += "\n| --- | ---: | ---: | ---: | ---: |"
    rows = []
    for name, r in d["rows"].items():
        off, on, ratio = r["off"], r["on"], r["ratio_on_off"]
        hb = f"{off['hbao_and_mips_ms']['median']:.0f} → {on['hbao_and_mips_ms']['median']:.0f} ms"
        wall = f"{off['wall_ms']['median']:.0f} → {on['wall_ms']['median']:.0f} ms"
        rows.append(f"| {name} | {hb} | {ratio['hbao_and_mips']:.2f}× | {wall} | {ratio['wall']:.2f}× |")
    size = d["size"] if isinstance(d["size"], str) else _size(*d["size"])
    rerun = f"python benchmarks/shader_ab.py depth_mips --runs {d['runs']}"
    tail = f"{_machine(d)} {size}, medians of {d['runs']} interleaved runs; `{rerun}`."
    return "\n".join([head, *rows, "", tail])


def readback() -> str:
    """encode_ao without read-back against the NumPy round trip, from readback.json."""
    d = _load("readback.json")
    head = (
        "| size | `encode_ao`, no read-back | the same + the AO read back | NumPy round trip |\n"
        "| --- | ---: | ---: | ---: |"
    )
    rows = []
    for r in d["rows"]:
        w = r["wall_ms"]
        ms = [f"{w[k]['median']:.0f} ms" for k in ("gpu", "ao_read", "numpy")]
        rows.append(f"| {r['size']}² | " + " | ".join(ms) + " |")
    m = d["meta"]
    n = d["rows"][0]["wall_ms"]["gpu"]["n"]
    tail = f"{_machine(m)} Wall time, medians of {n} interleaved rounds, {m['settings']}; "
    tail += "`python benchmarks/call_overhead.py readback`."
    return "\n".join([head, *rows, "", tail])


def _resolution_text(p: dict) -> str:
    """A preset's AO resolution: its name, or the rule of resolution 'auto' with ao_min_side
    ('≥ 512 AO texels': the coarsest of quarter, half and full that keeps that many on the
    image's shorter side)."""
    res = p.get("resolution", "auto")
    if res == "auto" and p.get("ao_min_side"):
        coarsest = p.get("ao_coarsest", "quarter")
        return f"≥ {p['ao_min_side']} AO texels" + ("" if coarsest == "quarter" else f", {coarsest} or finer")
    return res


def _preset_text(p: dict, first: dict | None) -> str:
    """A preset's settings in short: 'd8 s8, quarter, bilateral 2, max_radius_px 256,
    bias 0'; the blur, clamp and bias as 'same' when they equal the first preset's."""
    text = f"d{p['directions']} s{p['steps']}, {_resolution_text(p)}"
    if "layers" in p:
        text += f", layers {p['layers']!r}"
    if p.get("guard_band"):
        text += f", guard band {p['guard_band']:g} R"
    rest = {k: p.get(k) for k in ("blur", "blur_passes", "max_radius_px", "bias_deg")}
    if first is not None and rest == {k: first.get(k) for k in rest}:
        return text + ", same"
    blur = "no blur" if rest["blur"] == "none" else f"{rest['blur']} {rest['blur_passes']}"
    return text + f", {blur}, max_radius_px {rest['max_radius_px']:g}, bias {rest['bias_deg']:g}"


def _measured_presets(d: dict) -> dict:
    """The presets as accuracy_vs_time.json's run defined them (its 'preset NAME' rows'
    overrides): the presets now come from the corpus run, and may have moved since."""
    return {
        r["setting"].removeprefix("preset "): r["overrides"] for r in d["rows"] if r["setting"].startswith("preset ")
    }


def presets() -> str:
    """Each preset's GPU time, error and the ray tracer's time for the same error, HBAO
    and GTAO, at the preset's own resolution, from accuracy_vs_time.json (the presets as
    that run defined them)."""
    d = _load("accuracy_vs_time.json")
    PRESETS = _measured_presets(d)
    own = {(r["preset"], r["estimator"]): r for r in d["presets"] if r["own"]}
    head = (
        "| preset | settings | hbao ms | hbao mean abs / p99 | ray tracer, same error | gtao ms "
        "| gtao mean abs / p99 | ray tracer, same error |\n| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    rows, first = [], None
    for name in ("low", "medium", "high", "ultra"):
        cells = [name, _preset_text(PRESETS[name], first)]
        first = first or PRESETS[name]
        for est in ("hbao", "gtao"):
            r = own[(name, est)]
            cells += [
                f"{r['time_ms']:.0f}",
                f"{r['mae']:.3f} / {r['p99']:.2f}",
                f"{r['raytrace_ms_same_error']:.0f} ms",
            ]
        rows.append("| " + " | ".join(cells) + " |")
    m = d["meta"]
    tail = (
        f"*Measured on {m['adapter']} (lavapipe, not a GPU), {m['machine']}, {m['size']}×{m['size']}, "
        f"{m['truth_samples']}-ray truth, the presets as that run defined them; "
        "`python benchmarks/accuracy_vs_time.py`.*"
    )
    return "\n".join([head, *rows, "", tail])


def _corpus() -> tuple[dict, dict, dict]:
    """corpus_accuracy.json, its summary by (split, kind, size, estimator, setting), and
    the presets it measured."""
    d = _load("corpus_accuracy.json")
    return (
        d,
        {(s["split"], s["kind"], s["size"], s["estimator"], s["setting"]): s for s in d["summary"]},
        d["meta"]["presets"],
    )


def _corpus_tail(d: dict, what: str) -> str:
    m = d["meta"]
    return (
        f"*Measured on {m['adapter']} (lavapipe, not a GPU), {m['machine']}; the corpus of real models "
        f"(docs/accuracy-corpus.md), {what}, against Embree ray-traced truth; `python benchmarks/corpus_accuracy.py`.*"
    )


def corpus_presets() -> str:
    """Each preset's mean |error| on the corpus at every size of the run, held-out part
    (tuning part beside), HBAO and GTAO, and its GPU time, from corpus_accuracy.json."""
    d, summ, presets = _corpus()
    sizes = [p["size"] for p in d["meta"]["plan"]]
    head = (
        "| preset | settings | "
        + " | ".join(f"{e} mean abs, {z} held-out · tuning" for e in ("HBAO", "GTAO") for z in sizes)
        + " | "
        + " | ".join(f"HBAO GPU ms, {z} held-out" for z in sizes)
        + " |\n| --- | --- |"
        + " ---: |" * (3 * len(sizes))
    )
    rows, first = [], None
    for name, p in presets.items():
        cells = [name, _preset_text(p, first)]
        first = first or p
        own = f"{name} L{p.get('layers', 1)}"
        for est in ("hbao", "gtao"):
            for z in sizes:
                h, t = summ[("heldout", "all", z, est, own)], summ[("tuning", "all", z, est, own)]
                cells.append(f"{h['mae']:.4f} · {t['mae']:.4f}")
        cells += [f"{summ[('heldout', 'all', z, 'hbao', own)]['gpu_ms']:.0f}" for z in sizes]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join([head, *rows, "", _corpus_tail(d, "mean abs error over the images of each part")])


def corpus_kinds() -> str:
    """The 'high' preset by kind of model, one and two layers and 'auto', held-out part
    (tuning beside), HBAO and GTAO, at the run's second size, from corpus_accuracy.json."""
    d, summ, _ = _corpus()
    size = d["meta"]["plan"][min(1, len(d["meta"]["plan"]) - 1)]["size"]
    kinds = sorted({k for (sp, k, z, _, _) in summ if z == size and sp == "heldout"} - {"all"}) + ["all"]
    labels = ("high L1", "high L2", "high Lauto")
    head = (
        "| kind | "
        + " | ".join(
            f"{e} {lbl.removeprefix('high ').replace('L', 'layers ')}" for e in ("HBAO", "GTAO") for lbl in labels
        )
        + " |\n| --- |"
        + " ---: |" * 6
    )
    rows = []
    for k in kinds:
        cells = []
        for est in ("hbao", "gtao"):
            for lbl in labels:
                h, t = summ.get(("heldout", k, size, est, lbl)), summ.get(("tuning", k, size, est, lbl))
                cells.append(f"{h['mae']:.4f} · {t['mae']:.4f}" if h and t else "–")
        rows.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join([head, *rows, "", _corpus_tail(d, f"{size} px, 'high', mean abs error held-out · tuning")])


def resolutions() -> str:
    """What each AO resolution costs and loses (bilateral 2, max_radius_px 256), from accuracy_vs_time.json."""
    d = _load("accuracy_vs_time.json")
    by = {(r["estimator"], r["setting"]): r for r in d["summary"]}
    head = "| setting | estimator | full | half | quarter |\n| --- | --- | ---: | ---: | ---: |"
    rows = []
    for est, sampling, label in (
        ("hbao", "d8 s8", "HBAO"),
        ("hbao", "d16 s16", "HBAO"),
        ("gtao", "d16 s16", "GTAO (no attenuation)"),
    ):
        base = f"{sampling} bilat2 maxr256"
        cells = [by[(est, base + suffix)] for suffix in ("", " half", " quarter")]
        rows.append(
            f"| {sampling} | {label} | " + " | ".join(f"{r['time_ms']:.0f} / {r['mae']:.4f}" for r in cells) + " |"
        )
    return "\n".join([head, *rows, "", _accuracy_tail(d, "GPU ms / mean abs error")])


def layers() -> str:
    """Each preset's sampling and resolution with one and two depth layers, from
    accuracy_vs_time.json's variants (one layer: the preset's own run, or its L1
    variant where the preset picks layers 'auto'; two: its L2 variant)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    d = _load("accuracy_vs_time.json")
    PRESETS = _measured_presets(d)
    var = {(v["estimator"], v["preset"], v["variant"]): v for v in d["variants"]}
    scenes = ("city", "corner", "demo", "sphere_on_floor")
    head = (
        "| preset sampling | estimator | 1 layer | 2 layers | error ratio | time ratio | "
        + " | ".join(s.replace("_", " ") for s in scenes)
        + " |\n| --- | --- |"
        + " ---: |" * (4 + len(scenes))
    )
    rows = []
    for est, name in [("hbao", n) for n in ("low", "medium", "high", "ultra")] + [("gtao", "high")]:
        two = var[(est, name, "L2")]
        l1 = var.get((est, name, "L1"))
        if l1 is None:  # the preset marches one layer: its own run is the one-layer row
            one = (two["mae"], two["time_ms"], {s: two["per_scene"][s]["mae"] for s in scenes})
        else:
            one = (l1["mae_variant"], l1["time_ms_variant"], {s: l1["per_scene"][s]["mae_variant"] for s in scenes})
        p = PRESETS[name]
        ratios = [two["per_scene"][s]["mae_variant"] / one[2][s] for s in scenes]
        cells = [
            f"{name} (d{p['directions']} s{p['steps']} {_resolution_text(p)})",
            est.upper(),
            f"{one[0]:.4f}, {one[1]:.0f} ms",
            f"{two['mae_variant']:.4f}, {two['time_ms_variant']:.0f} ms",
            f"{two['mae_variant'] / one[0]:.2f}",
            f"{two['time_ms_variant'] / one[1]:.2f}",
            *(f"{r:.2f}" for r in ratios),
        ]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join([head, *rows, "", _accuracy_tail(d, "mean abs error, GPU ms; the scene columns: error ratios")])


def _accuracy_tail(d: dict, what: str) -> str:
    m = d["meta"]
    return (
        f"*Measured on {m['adapter']} (lavapipe, not a GPU), {m['machine']}, {m['size']}×{m['size']}, "
        f"{m['truth_samples']}-ray truth ({what}); `python benchmarks/accuracy_vs_time.py`.*"
    )


def settings() -> str:
    """Every field of Settings: name, default, unit, range, what and why (Settings.table_markdown)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # the checkout's package, whether or not one is installed
    from hbao_wgpu import Settings

    return Settings.table_markdown()


#: table name -> (the doc it is in, the function that makes it)
TABLES = {
    "pass_times": ("performance", pass_times),
    "preset_times": ("performance", preset_times),
    "tiles_ab": ("performance", tiles_ab),
    "startup": ("performance", startup),
    "call_overhead": ("performance", call_overhead),
    "gather_ceiling": ("performance", gather_ceiling),
    "depth_mips_ab": ("performance", depth_mips_ab),
    "readback": ("performance", readback),
    "settings": ("readme", settings),
    "presets": ("readme", corpus_presets),
    "corpus_kinds": ("readme", corpus_kinds),
    "presets_accuracy": ("accuracy", presets),
    "resolutions": ("accuracy", resolutions),
    "layers": ("accuracy", layers),
}


def render_doc(text: str, doc: str) -> str:
    """`text` with every table of `doc` regenerated between its markers; a table
    whose markers are missing is a ValueError (a doc must not lose a table silently)."""
    for name, (where, make) in TABLES.items():
        if where != doc:
            continue
        pattern = re.compile(rf"(<!-- table:{name} -->\n).*?(<!-- /table:{name} -->)", re.S)
        if not pattern.search(text):
            where = DOCS[doc].relative_to(ROOT)
            raise ValueError(f"{where} has no '<!-- table:{name} -->' ... '<!-- /table:{name} -->' markers")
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
