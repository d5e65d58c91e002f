"""Files in and out.

In: only regular files are read (a FIFO blocks forever, /dev/zero never ends).
Out: atomic output (a temporary file beside the target, then a rename, so a reader
or an interrupted run never sees a half-written file), an output is never one of
the inputs, and outputs of an untrusted description stay inside their folder.
"""

from __future__ import annotations

import errno
import hashlib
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


def make_folder(folder: str, advice: str = "choose an output path in a folder (or move that file away)") -> str:
    """`folder`, created with its parents if needed.  A part of it that is a file, not a
    folder, is an OSError that names it and says what to do (it was "[Errno 17] File
    exists": tests/cpu/test_reliability_26.py::test_output_under_a_file_names_it)."""
    probe = os.path.abspath(folder)
    while not os.path.lexists(probe) and os.path.dirname(probe) != probe:
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise OSError(
            errno.EEXIST,
            f"{probe} is a file, not a folder: {advice}",
        )
    os.makedirs(folder, exist_ok=True)
    return folder


def _parent_folder(path: str) -> str:
    """The folder of `path`, created if needed (`make_folder`)."""
    return make_folder(os.path.dirname(os.path.abspath(path)))


def _temporary(path: str, ext: str) -> tuple[str, int]:
    """(name, fd) of a new temporary beside `path`, created exclusively and never through a
    symlink (O_EXCL | O_NOFOLLOW): a link planted under its name is removed, not followed."""
    tmp = f"{path}.tmp{os.getpid()}-{threading.get_ident()}{ext}"
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        return tmp, os.open(tmp, flags, 0o644)
    except FileExistsError:  # a leftover of a killed run of this pid and thread, or a planted link
        os.remove(tmp)
        return tmp, os.open(tmp, flags, 0o644)


def _write_all(fd: int, data) -> None:
    """os.write until all of `data` is written (a short write is retried; a full disk raises)."""
    view = memoryview(data).cast("B")
    while view:
        n = os.write(fd, view)
        view = view[n:]


class _Sink:
    """A binary file object over a raw fd for np.save: every write goes to the fd at
    once (nothing is buffered, so a full disk raises here and nothing is left to fail
    later in a destructor) and into the SHA-256 of what was written."""

    def __init__(self, fd: int):
        self.fd, self.sha = fd, hashlib.sha256()

    def write(self, data) -> int:
        _write_all(self.fd, data)
        self.sha.update(data)
        return memoryview(data).nbytes

    def flush(self) -> None:
        pass


def _atomic(path: str, fill, ext: str = "", fsync: bool = False) -> str:
    """fill(sink) into a new temporary beside `path` (its folder created), then a rename
    onto `path` (which replaces a symlink there, never its target); the temporary is
    removed on failure.  Returns the SHA-256 (hex) of the bytes written."""
    _parent_folder(path)
    tmp, fd = _temporary(path, ext)
    try:
        try:
            sink = _Sink(fd)
            fill(sink)
            if fsync:
                os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        return sink.sha.hexdigest()
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)


def atomic_write(path: str, write, ext: str = "") -> None:
    """Call write(tmp_path) on a temporary file beside `path` (its parent folder is
    created; the temporary itself is created first, exclusively and not through a
    symlink), then rename it onto `path`; the temporary is removed on failure."""
    _parent_folder(path)
    tmp, fd = _temporary(path, ext)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)


def write_bytes(path: str, data, ext: str = "", fsync: bool = False) -> str:
    """Write `data` atomically; returns its SHA-256 (hex)."""
    return _atomic(path, lambda sink: sink.write(data), ext, fsync)


def naming(path: str, e: OSError) -> OSError:
    """An OSError like `e` (same errno) whose message names the file that could not be
    written (test_full_disk_on_outputs_names_the_file, test_cli_unwritable_output_is_a_clear_error)."""
    if e.errno is None:
        return OSError(f"could not write {path}: {e}")
    return OSError(e.errno, f"could not write {path}: {e.strerror or e}")


def write_text(path: str, text: str, fsync: bool = False) -> str:
    """Write a text file (UTF-8) atomically (optionally fsynced before the rename);
    returns the SHA-256 (hex) of its bytes."""
    return write_bytes(path, text.encode("utf-8"), fsync=fsync)


def png_bytes(ao: np.ndarray, bits: int = 8) -> bytes:
    """AO (H, W) in [0, 1] as a grey 8- or 16-bit PNG, encoded in memory."""
    import imageio.v3 as iio

    scale, dtype = (255, np.uint8) if bits == 8 else (65535, np.uint16)
    img = np.round(np.clip(ao, 0, 1) * scale).astype(dtype)
    return iio.imwrite("<bytes>", img, extension=".png")


def write_png(path: str, ao: np.ndarray, bits: int = 8) -> str:
    """Write AO (H, W) in [0, 1] as a grey 8- or 16-bit PNG, atomically; returns the
    SHA-256 (hex) of the file.  The PNG is encoded in memory and written here, so a full
    disk is one OSError (imageio writing the file itself left an "Exception ignored ...
    [Errno 28]" traceback from its destructor: test_full_disk_prints_no_traceback_noise)."""
    return write_bytes(path, png_bytes(ao, bits), ".png")


def write_npy(path: str, arr: np.ndarray) -> str:
    """np.save, atomically; returns the SHA-256 (hex) of the file."""
    return _atomic(path, lambda sink: np.save(sink, arr), ".npy")


def sha256_file(path: str) -> str | None:
    """SHA-256 (hex) of a regular file (not followed through a symlink), or None when it
    is not one or cannot be read."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        sha = hashlib.sha256()
        while chunk := os.read(fd, 1 << 20):
            sha.update(chunk)
        return sha.hexdigest()
    except OSError:
        return None
    finally:
        os.close(fd)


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


def read_text(path: str, what: str, limit: int, setting: str) -> str:
    """The UTF-8 text of a regular file of at most `limit` bytes; every failure is a
    ValueError naming `what` and the file: a FIFO or device (`regular_file`), a file
    over the limit (checked before reading, and bounded while reading should it grow;
    `setting` names where the limit is set) or one that is not UTF-8
    (tests/cpu/test_reliability_26.py::test_unreadable_camera_lists_are_errors_naming_the_file)."""
    size = regular_file(path, what).st_size
    with open(path, "rb") as f:
        data = f.read(limit + 1) if size <= limit else b""
    if max(size, len(data)) > limit:
        raise ValueError(
            f"{what} {path} is too large ({max(size, len(data))} bytes); the limit is {limit} bytes ({setting})"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{what} {path} is not a UTF-8 text file (byte {e.start}: {e.reason})") from None


def nesting_depth(value, limit: int) -> int:
    """How deeply lists and dicts nest in `value` (a scalar: 0), counted without
    recursion and given up past `limit` (returns limit + 1)."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (list, dict)):
            if d + 1 > limit:
                return limit + 1
            deepest = max(deepest, d + 1)
            stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


def open_own(path: str, flags: int, what: str) -> int:
    """os.open of a file the program owns (a batch's manifest): never through a symlink
    (O_NOFOLLOW) and only a regular file (a FIFO is not waited on: O_NONBLOCK), so a
    link planted in an output folder neither redirects a write nor blocks a read.
    OSError naming `what`, the path and what to do otherwise."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
    except OSError:
        if os.path.islink(path):
            raise OSError(
                errno.ELOOP,
                f"{what} {path} is a symbolic link (to {os.readlink(path)}); it is never followed: "
                "remove it and run again",
            ) from None
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OSError(errno.EEXIST, f"{what} {path} is not a regular file; remove it and run again")
    os.set_blocking(fd, True)
    return fd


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
