"""One batch per output folder: an exclusive flock on ``out_dir/.batch.lock``, held
for the whole run, so two runs never interleave manifest records or delete each
other's temporaries (test_second_batch_on_one_folder_is_refused)."""

from __future__ import annotations

import errno
import fcntl
import os
import socket

LOCK_FILE = ".batch.lock"
_READ_ONLY = (errno.EROFS, errno.EACCES, errno.EPERM)


class OutputInUse(OSError):
    """The output folder is locked by another batch."""


def _open_lock_file(path: str) -> int:
    return os.open(path, os.O_RDWR | os.O_CREAT, 0o644)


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
            if e.errno not in _READ_ONLY:
                raise
            self.why = e
            return self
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
