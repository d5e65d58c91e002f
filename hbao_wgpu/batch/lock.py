"""One batch per output folder: an exclusive flock on ``out_dir/.batch.lock``, held
for the whole run, so two runs never interleave manifest records or delete each
other's temporaries (test_second_batch_on_one_folder_is_refused).

The lock file is opened without following a symlink (O_NOFOLLOW) and used only if it
is a regular file with no other name (one hard link): a ``.batch.lock`` that leads
elsewhere is refused before anything is written, so its target is never truncated
(tests/cpu/test_reliability_26.py::test_lock_file_that_leads_elsewhere_is_refused)."""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import stat

LOCK_FILE = ".batch.lock"
_READ_ONLY = (errno.EROFS, errno.EACCES, errno.EPERM)


class OutputInUse(OSError):
    """The output folder is locked by another batch."""


def _open_lock_file(path: str) -> int:
    return os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)


def _refuse(path: str, why: str) -> OSError:
    return OSError(
        errno.EEXIST,
        f"{path} {why}: a batch writes its lock there and never follows it elsewhere; "
        "remove it (or choose another --out) and run again",
    )


def _checked(fd: int, path: str) -> int:
    """`fd` if it is a regular file of one name; closed and an OSError otherwise."""
    st = os.fstat(fd)
    why = None
    if not stat.S_ISREG(st.st_mode):
        why = "is not a regular file"
    elif st.st_nlink != 1:
        why = f"is a hard link to a file of {st.st_nlink} names"
    if why is not None:
        os.close(fd)
        raise _refuse(path, why)
    return fd


class OutputLock:
    """Context manager.  `read_only` is True when the folder cannot be written (the
    lock file cannot be created; `why` is that error): the run may then only check
    what is there."""

    def __init__(self, out_dir: str):
        self.out_dir = out_dir
        self.path = os.path.join(out_dir, LOCK_FILE)
        self.fd: int | None = None
        self.why: OSError | None = None

    @property
    def read_only(self) -> bool:
        return self.why is not None

    def __enter__(self) -> OutputLock:
        try:
            fd = _open_lock_file(self.path)
        except OSError as e:
            if os.path.islink(self.path):  # ELOOP (or EMLINK on some systems)
                raise _refuse(self.path, f"is a symbolic link (to {os.readlink(self.path)})") from None
            if os.path.isdir(self.path):  # EISDIR: "[Errno 21] Is a directory" said neither what nor what to do
                raise _refuse(self.path, "is a folder") from None
            if e.errno not in _READ_ONLY:
                raise
            self.why = e
            return self
        fd = _checked(fd, self.path)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "pid ? on host ?"
            os.close(fd)
            raise OutputInUse(
                f"output folder {self.out_dir} is in use by another batch ({holder}); wait for it to finish "
                "or choose another --out",
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on host {socket.gethostname()}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None
        return False
