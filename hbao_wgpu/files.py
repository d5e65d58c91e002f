"""Files in and out.

In: only regular files are read (a FIFO blocks forever, /dev/zero never ends).
Out: atomic output (a temporary file beside the target, then a rename, so a reader
or an interrupted run never sees a half-written file), an output is never one of
the inputs, and outputs of an untrusted description stay inside their folder.
"""

from __future__ import annotations

import os
import re
import stat
import threading

import numpy as np

# Temporaries are named <target>.tmp<pid>-<thread id><ext>; is_temporary() finds leftovers.
_TMP_RE = re.compile(r"\.tmp\d+-\d+(\.png|\.npy|\.json|\.jsonl)?$")


def is_temporary(name: str) -> bool:
    """True for a temporary left by atomic_write (e.g. after a SIGKILL)."""
    return bool(_TMP_RE.search(name))


def atomic_write(path: str, write, ext: str = "") -> None:
    """Call write(tmp_path) on a temporary file beside `path` (its parent folder is
    created), then rename it onto `path`; the temporary is removed on failure."""
    parent = os.path.dirname(os.path.abspath(path))
    os.makedirs(parent, exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}-{threading.get_ident()}{ext}"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def naming(path: str, e: OSError) -> OSError:
    """An OSError like `e` (same errno) whose message names the file that could not be
    written (test_full_disk_on_outputs_names_the_file, test_cli_unwritable_output_is_a_clear_error)."""
    if e.errno is None:
        return OSError(f"could not write {path}: {e}")
    return OSError(e.errno, f"could not write {path}: {e.strerror or e}")


def write_text(path: str, text: str, fsync: bool = False) -> None:
    """Write a text file atomically (optionally fsynced before the rename)."""

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())

    atomic_write(path, write)


def write_png(path: str, ao: np.ndarray, bits: int = 8) -> None:
    """Write AO (H, W) in [0, 1] as a grey 8- or 16-bit PNG, atomically."""
    import imageio.v3 as iio

    scale, dtype = (255, np.uint8) if bits == 8 else (65535, np.uint16)
    img = np.round(np.clip(ao, 0, 1) * scale).astype(dtype)
    atomic_write(path, lambda tmp: iio.imwrite(tmp, img), ".png")


def write_npy(path: str, arr: np.ndarray) -> None:
    """np.save, atomically."""
    atomic_write(path, lambda tmp: np.save(tmp, arr), ".npy")


def regular_file(path: str, what: str) -> os.stat_result:
    """os.stat of `path` (symlinks followed) if it is a regular file; ValueError naming
    `what` and the path otherwise: a FIFO, a device (/dev/zero) or a folder would block,
    never end or fail obscurely when read (tests/cpu/test_inputs.py)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ValueError(f"{what} not found: {path}") from None
    except OSError as e:
        raise ValueError(f"{what} cannot be read: {path}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a FIFO, device or socket)"
        raise ValueError(f"{what} must be a regular file, but {path} is {kind}")
    return st


def _same_file(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links
    except OSError:  # one of them does not exist (yet)
        return False


def check_outputs(outputs, inputs=()) -> None:
    """ValueError if an output is one of the inputs or two outputs are the same file
    (symlinks and hard links included), before anything is written.

    outputs, inputs: [(what, path), ...], `what` naming the option or key in the message
    (tests/integration/test_cli.py::test_outputs_never_overwrite_inputs)."""
    outputs, inputs = list(outputs), list(inputs)
    for i, (what, path) in enumerate(outputs):
        for in_what, in_path in inputs:
            if _same_file(path, in_path):
                raise ValueError(f"{what} {path} is the {in_what} being read; write the output to another path")
        for other_what, other in outputs[:i]:
            if _same_file(path, other):
                raise ValueError(f"{what} and {other_what} are the same file ({path}); give each output its own path")


def check_extension(what: str, path: str, ext: str) -> None:
    """ValueError unless `path` ends in `ext` (case-insensitive)."""
    if not path.lower().endswith(ext):
        raise ValueError(f"{what} must be a path ending in {ext}, got {path!r}")


def confined(path: str, root: str, what: str) -> str:
    """`path` (relative to `root`) as an absolute path, if it lies inside `root` once
    symlinks are resolved; ValueError otherwise.  Keeps a description written by
    someone else (a scene file) from writing elsewhere
    (tests/integration/test_scenefile.py::test_outputs_stay_in_the_scene_folder)."""
    if os.path.isabs(path):
        raise ValueError(f"{what} must be a relative path inside {root}, got the absolute path {path!r}")
    full = os.path.join(root, path)
    real_root = os.path.realpath(root)
    if os.path.commonpath([real_root, os.path.realpath(full)]) != real_root:
        raise ValueError(
            f"{what} must stay inside {root} (symlinks resolved), got {path!r} -> {os.path.realpath(full)}"
        )
    return os.path.abspath(full)
