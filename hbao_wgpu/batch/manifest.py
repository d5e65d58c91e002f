"""manifest.jsonl: one JSON record a line, appended whole or not at all; read back
with the latest record of each id winning and a torn last line dropped."""

from __future__ import annotations

import errno
import hashlib
import json
import os
from collections.abc import Iterable
from dataclasses import asdict

from ..files import is_temporary, naming, write_text

MANIFEST = "manifest.jsonl"
SUMMARY = "summary.json"

_os_write = os.write  # the one call that appends records (tests make it fail: a full disk)


def read_manifest(path: str) -> dict:
    """id -> latest record.  Lines that do not parse (a torn tail) are dropped."""
    return read_manifest_state(path)[0]


def read_manifest_state(path: str) -> tuple[dict, bool]:
    """(id -> latest record, whether rewriting it would change it: torn or bad lines,
    superseded records)."""
    recs: dict = {}
    lines = 0
    dirty = False
    if not os.path.exists(path):
        return recs, False
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            lines += 1
            if not line.endswith("\n"):
                dirty = True
                break  # torn last line of a killed run
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                dirty = True
                continue
            if isinstance(r, dict) and "id" in r:
                recs.pop(r["id"], None)
                recs[r["id"]] = r
            else:
                dirty = True
    return recs, dirty or lines != len(recs)


def write_manifest_atomic(path: str, records: Iterable[dict]) -> None:
    write_named(path, "".join(json.dumps(r) + "\n" for r in records), fsync=True)


def write_named(path: str, text: str, fsync: bool = False) -> None:
    """`write_text` (atomic) whose OSError names the file (test_full_disk_on_outputs_names_the_file)."""
    try:
        write_text(path, text, fsync=fsync)
    except OSError as e:
        raise naming(path, e) from e


class ManifestWriter:
    """Appends records to the manifest, each whole or not at all: a failed or short
    write (a full disk) is cut back off the file and raised as an OSError that names
    the manifest (test_full_disk_on_the_manifest_keeps_it_whole)."""

    def __init__(self, path: str):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def append(self, rec: dict):
        data = (json.dumps(rec) + "\n").encode("utf-8")
        start = os.lseek(self.fd, 0, os.SEEK_END)  # only this run appends: it holds the folder's lock
        try:
            n = _os_write(self.fd, data)
            if n != len(data):
                raise OSError(errno.ENOSPC, "No space left on device (short write)")
        except OSError as e:
            try:
                os.ftruncate(self.fd, start)
            except OSError:
                pass
            raise OSError(
                e.errno,
                f"could not append to the manifest {self.path}: {e.strerror or e}; the record of "
                f"{rec.get('id')} was not written (the manifest is whole; run again to resume)",
            ) from e

    def close(self):
        try:
            os.fsync(self.fd)
        finally:
            os.close(self.fd)


def mesh_stamp(mesh: str):
    """(size, mtime in ns) of a mesh file, so an edited mesh is rendered again on resume."""
    try:
        st = os.stat(mesh)
        return [st.st_size, st.st_mtime_ns]
    except OSError:
        return None  # unreadable: the item fails and is recorded as such


def item_key(mesh: str, view: dict, cfg, outputs: dict) -> str:
    blob = json.dumps(
        {
            "mesh": os.path.abspath(mesh),
            "stamp": mesh_stamp(mesh),
            "view": view,
            "size": [cfg.width, cfg.height],
            "settings": asdict(cfg.settings),
            "outputs": sorted(outputs),
            "bits": cfg.png_bits,
        },
        sort_keys=True,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def item_complete(item, rec: dict | None, out_dir: str) -> bool:
    """True when the manifest says ok for this exact item and all its files exist."""
    if not rec or rec.get("status") != "ok" or rec.get("key") != item.key:
        return False
    if rec.get("outputs") != item.outputs:
        return False
    return all(
        os.path.isfile(os.path.join(out_dir, f)) and os.path.getsize(os.path.join(out_dir, f)) > 0
        for f in item.outputs.values()
    )


def clean_temporaries(out_dir: str) -> int:
    """Remove temporaries left by a killed run; call it holding the folder's lock only
    (another run's temporaries are live files: test_second_batch_on_one_folder_is_refused)."""
    n = 0
    for f in os.listdir(out_dir):
        if is_temporary(f):
            try:
                os.remove(os.path.join(out_dir, f))
                n += 1
            except OSError:
                pass
    return n
