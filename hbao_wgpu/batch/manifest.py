"""manifest.jsonl: one JSON record a line, appended whole or not at all; read back
with the latest record of each id winning and a torn last line dropped."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import stat
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import asdict

from ..files import is_temporary, naming, open_own, sha256_file, write_text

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
    if not os.path.lexists(path):
        return recs, False
    with os.fdopen(open_own(path, os.O_RDONLY, "manifest"), encoding="utf-8", errors="replace") as fh:
        for line in fh:
            lines += 1
            if not line.endswith("\n"):
                dirty = True
                break  # torn last line of a killed run
            try:
                r = json.loads(line)
            except (json.JSONDecodeError, RecursionError):  # a line nested too deeply is not a record either
                dirty = True
                continue
            # a record's id is a string: another value (a list is not even hashable) is a bad line
            # (tests/cpu/test_reliability_26.py::test_manifest_lines_that_are_not_records_are_dropped)
            if isinstance(r, dict) and isinstance(r.get("id"), str):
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


# Room on the output's disk for summary.json, taken when a run starts writing and given
# back to write the summary if the disk has filled up by the end, so a full disk stops
# a run with its summary written (tests/integration/test_reliability_26.py::test_summary_is_written_on_a_full_disk).
SUMMARY_RESERVE = ".summary.reserve"
SUMMARY_ROOM = 64 << 10  # bytes: a summary is far smaller (errors in it are cut to 2000 characters)


def reserve_summary_room(out_dir: str) -> None:
    """Reserve SUMMARY_ROOM bytes for summary.json (nothing happens if there is no room)."""
    try:
        write_text(os.path.join(out_dir, SUMMARY_RESERVE), " " * SUMMARY_ROOM, fsync=True)
    except OSError:
        pass


def write_summary(out_dir: str, summary: dict) -> None:
    """summary.json, atomically; on a full disk the reserved room is given back first
    and the write tried again.  The reservation is removed either way."""
    path, room = os.path.join(out_dir, SUMMARY), os.path.join(out_dir, SUMMARY_RESERVE)
    text = json.dumps(summary, indent=1)
    try:
        write_named(path, text)
    except OSError as e:
        if e.errno not in (errno.ENOSPC, errno.EDQUOT) or not os.path.lexists(room):
            raise
        os.remove(room)
        write_named(path, text)
    finally:
        if os.path.lexists(room):
            os.remove(room)


class ManifestWriter:
    """Appends records to the manifest, each whole or not at all: a failed or short
    write (a full disk) is cut back off the file and raised as an OSError that names
    the manifest (test_full_disk_on_the_manifest_keeps_it_whole)."""

    def __init__(self, path: str):
        self.path = path
        self.fd = open_own(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, "manifest")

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


def item_key(mesh: str, view: dict, cfg, outputs: dict, shared: dict | None = None, view_json=None) -> str:
    """The resume key of an item.  shared: what every view of the mesh has in common
    (`key_parts`) and view_json: the view as JSON text, computed once by `planning.plan`
    (asdict of the settings and json.dumps for each item made planning take 280 us an
    item: 56 s for 200,000).  The key is the same either way."""
    parts = {
        **(key_parts(mesh, cfg) if shared is None else shared),
        "view": _dumped(view) if view_json is None else view_json,
        "outputs": _dumped(sorted(outputs)),
    }
    # json.dumps of the whole dict with sort_keys, assembled from parts dumped the same way
    blob = "{" + ", ".join(f'"{k}": {parts[k]}' for k in _KEY_ORDER) + "}"
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


_KEY_ORDER = ("bits", "mesh", "outputs", "settings", "size", "stamp", "view")  # sorted


def _dumped(v) -> str:
    return json.dumps(v, sort_keys=True)


def key_parts(mesh: str, cfg) -> dict:
    """The parts of `item_key` that every view of `mesh` shares, as JSON text."""
    return {
        "mesh": _dumped(os.path.abspath(mesh)),
        "stamp": _dumped(mesh_stamp(mesh)),
        "size": _dumped([cfg.width, cfg.height]),
        "settings": _dumped(asdict(cfg.settings)),
        "bits": _dumped(cfg.png_bits),
    }


def item_complete(item, rec: dict | None, out_dir: str) -> bool:
    """True when the manifest says ok for this exact item and each of its files holds
    what was written: the SHA-256 the record keeps for it (``checksums``), so a file
    replaced or damaged after the run, of the same size or not, is rendered again
    (tests/cpu/test_reliability_26.py::test_resume_verifies_what_it_keeps).  A record
    without checksums (written before they were kept) is not complete."""
    if not rec or rec.get("status") != "ok" or rec.get("key") != item.key:
        return False
    if rec.get("outputs") != item.outputs:
        return False
    sums = rec.get("checksums")
    if not isinstance(sums, dict):
        return False
    return all(sums.get(kind) == f"sha256:{file_digest(os.path.join(out_dir, f))}" for kind, f in item.outputs.items())


_digests: OrderedDict = OrderedDict()  # (path, identity of the file) -> SHA-256, most recent last
_DIGEST_CACHE = 1 << 16


def file_digest(path: str) -> str | None:
    """SHA-256 (hex) of a regular file (not through a symlink), or None; remembered for
    the file as it is (inode, size, mtime, ctime), so the summary and the contact sheet
    do not read again what the resume check has just read."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    key = (path, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if key in _digests:
        _digests.move_to_end(key)
        return _digests[key]
    digest = sha256_file(path)
    _digests[key] = digest
    if len(_digests) > _DIGEST_CACHE:
        _digests.popitem(last=False)
    return digest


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
