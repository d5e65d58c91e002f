"""Every relative link of README.md and docs/*.md leads to a file of the checkout, and
every #anchor to a heading of its target (GitHub's heading ids), so moving material
between the docs cannot leave a link dangling."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _docs() -> list[Path]:
    """README.md and docs/*.md as committed (a doc still being written, not yet added to
    git, is checked once it is); every one of them without git."""
    found = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    try:
        out = subprocess.run(["git", "ls-files", "README.md", "docs"], cwd=ROOT, capture_output=True, text=True)
    except OSError:
        return found
    tracked = {ROOT / f for f in out.stdout.split()} if out.returncode == 0 else set(found)
    return [p for p in found if p in tracked]


DOCS = _docs()
LINK = re.compile(r"\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def slug(heading: str) -> str:
    """GitHub's id of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*]", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text())
    return {slug(m.group(1)) for m in re.finditer(r"^#+ (.+)$", text, re.M)}


def test_slug_follows_github():
    assert slug("Cameras, resolution, layers") == "cameras-resolution-layers"
    assert slug("AO on your own GPU textures (`encode_ao`)") == "ao-on-your-own-gpu-textures-encode_ao"


def test_relative_links_resolve():
    assert len(DOCS) >= 8
    bad = []
    for doc in DOCS:
        for target in LINK.findall(FENCE.sub("", doc.read_text())):
            if re.match(r"[a-z]+:", target):
                continue  # http(s), mailto: not checked here
            file, _, anchor = target.partition("#")
            dest = (doc.parent / file).resolve() if file else doc
            if not dest.exists():
                bad.append(f"{doc.name}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                bad.append(f"{doc.name}: {target} (no such heading)")
    assert not bad, "\n".join(bad)
