"""What `hbao-wgpu batch` prints at the end of a run, and its exit status."""

from __future__ import annotations

import os
import sys


def report_interrupted(s: dict | None, stream=None) -> int:
    """The interruption line; exit status 130 (as for SIGINT)."""
    print(
        "hbao-wgpu batch: interrupted"
        + (
            f"; {s['ok']}/{s['total']} items complete, run the same command again to resume (manifest: {s['manifest']})"
            if s
            else ""
        ),
        file=stream or sys.stderr,
    )
    return 130


def report_summary(s: dict, quiet: bool = False, out=None, err=None) -> int:
    """The summary line and where the pictures are (unless quiet and all went well),
    the failures grouped by mesh and error, the items whose files went missing; exit
    status 0 only when every planned item has its files (test_summary_counts_files)."""
    out, err = out or sys.stdout, err or sys.stderr
    if not quiet or s["failed"]:
        a = s["adapter"] or {}
        print(
            f"batch: {s['total']} items: {s['ok']} ok ({s['skipped']} already complete, "
            f"{s['rendered']} rendered this run), {s['failed']} failed; "
            f"{s['wall_s']:.1f} s, {s['items_per_s'] or 0:.2f} items/s"
            + (f"; adapter: {a.get('device')} ({a.get('adapter_type')}, {a.get('backend_type')})" if a else ""),
            file=out,
        )
        if s.get("flagged"):
            shown = ", ".join(f"{f['id']} ({', '.join(f['flags'])})" for f in s["flagged_items"][:3])
            print(f"flagged: {s['flagged']} item(s) whose picture may be empty or open, e.g. {shown}", file=out)
        if s.get("index"):
            n = len(s.get("contact_sheets") or ())
            print(f"pictures: {os.path.join(s['out_dir'], s['index'])} ({n} contact sheet(s))", file=out)
    for line in _problems(s):
        print(line, file=err)
    return 0 if s["ok"] == s["total"] else 1


def _problems(s: dict) -> list[str]:
    """The lines for stderr: the failures grouped by mesh and error (the first five
    groups), then the items whose files went missing."""
    lines = []
    if s["failed"]:
        lines.append(
            f"hbao-wgpu batch: {s['failed']} item(s) failed; see {s['manifest']} "
            f'(records with "status": "failed" carry the error), e.g.:'
        )
        shown: dict = {}
        for f in s["failed_items"]:
            shown.setdefault((f["mesh"], f["error"]), []).append(f["id"])
        lines += [f"  {mesh} ({len(ids)}+ item(s), e.g. {ids[0]}): {e}" for (mesh, e), ids in list(shown.items())[:5]]
    if s["missing"]:
        lines.append(
            f"hbao-wgpu batch: {s['missing']} item(s) are not complete (files missing, e.g. "
            f"{', '.join(s['missing_items'][:3])}); run again to render them"
        )
    return lines
