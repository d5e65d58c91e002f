"""Atomic file output: a temporary file beside the target, then a rename, so a
reader (or an interrupted run) never sees a half-written file."""

from __future__ import annotations

import os
import re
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
