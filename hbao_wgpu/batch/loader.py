"""Mesh loads that can be stopped: a child Python process reads and checks each mesh
(`scene.to_soup`, what `work.load_mesh` does) and sends the triangles back; a load
that runs past its item's time limit is stopped by killing the process (the next
load starts a new one; its start-up is not counted in any item's time).

A thread cannot be stopped: with loads in threads, three 1.5 GB files that each ran over
``--item-timeout 3`` went on loading after their items had failed (7.8 GB at the peak,
85 s of wall time).  In the child each load ends when its item does, and the child's
address space is bounded by ``loader_memory_bytes`` (hbao_wgpu.bounds; 16 GiB), so a
file that parses into more memory fails as its own item instead of exhausting the
machine (tests/integration/test_reliability_26.py::test_item_timeout_stops_the_load).

Protocol, over the child's stdin and a private copy of its stdout: a message is an
8-byte little-endian length and a pickle; the parent sends a path (None: exit), the
child answers ("ok", vertices, faces, part_ranges) or ("error", type name, message),
after a first "ready" once its imports are done.
"""

from __future__ import annotations

import atexit
import os
import pickle
import selectors
import signal
import subprocess
import sys
import threading
import time

_HEADER = 8
STARTUP_S = 120.0  # how long the child may take to import trimesh and NumPy


class LoaderDied(RuntimeError):
    """The loader process ended without an answer (killed by a signal, say)."""


def _env() -> dict:
    """The child's environment: this package importable, one BLAS thread (no address
    space spent on thread pools)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    threads = {k: "1" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    return {**os.environ, **threads, "PYTHONPATH": path}


class Loader:
    """One loader process, started on first use; `load` is safe to call from one thread
    at a time (a lock serialises callers)."""

    def __init__(self):
        self.proc: subprocess.Popen | None = None
        self._lock = threading.Lock()

    def _start(self) -> subprocess.Popen:
        from ..bounds import limit

        # The child bounds its own address space first (no preexec_fn: forking a process
        # with threads, as a batch has, must not run Python before the exec).
        cap = limit("loader_memory_bytes")
        cmd = [sys.executable, "-c", f"from hbao_wgpu.batch.loader import serve; serve({cap})"]
        proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=_env(), close_fds=True
        )
        self.proc = proc
        try:  # its imports take a second or two: not part of any item's time limit
            ready = _receive(proc.stdout, time.monotonic() + STARTUP_S)
        except (TimeoutError, OSError, EOFError, pickle.UnpicklingError) as e:
            self._kill()
            raise LoaderDied(f"the mesh loader process did not start ({type(e).__name__}: {e})") from None
        if ready != "ready":
            self._kill()
            raise LoaderDied(f"the mesh loader process did not start (it said {ready!r})")
        return proc

    def load(self, path: str, limit_s: float):
        """The TriangleSoup of `path`, or raises: ValueError (a bad mesh, as load_mesh
        raises it), MemoryError (over loader_memory_bytes), TimeoutError (over limit_s:
        the load is stopped) or LoaderDied."""
        from ..scene import TriangleSoup

        with self._lock:
            proc = self.proc if self.proc is not None and self.proc.poll() is None else self._start()
            deadline = time.monotonic() + limit_s
            try:
                _send(proc.stdin, os.fspath(path))
                reply = _receive(proc.stdout, deadline)
            except TimeoutError:
                self._kill()
                raise TimeoutError(
                    f"loading {path} took longer than the item time limit of {limit_s:g} s "
                    "(item_timeout_s, --item-timeout); the load was stopped and the item skipped"
                ) from None
            except (OSError, EOFError, pickle.UnpicklingError) as e:
                code = self._kill()
                how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"
                raise LoaderDied(f"the mesh loader process died loading {path} ({how}): {e}") from None
        if reply[0] == "ok":
            _, vertices, faces, ranges = reply
            return TriangleSoup(vertices, faces, ranges)
        _, kind, message = reply
        if kind == "ValueError":
            raise ValueError(message)
        if kind == "MemoryError":
            from ..bounds import where

            raise MemoryError(
                f"loading {path} needs more memory than the loader may take ({where('loader_memory_bytes')}); "
                "raise the bound for a file you trust"
            )
        raise RuntimeError(f"{kind}: {message}")

    def _kill(self) -> int | None:
        proc, self.proc = self.proc, None
        if proc is None:
            return None
        if proc.poll() is None:
            proc.kill()
        for f in (proc.stdin, proc.stdout):
            try:
                if f is not None:
                    f.close()
            except OSError:
                pass
        return proc.wait()

    def abort(self) -> None:
        """Stop the load in progress, from any thread (a batch that stops: Ctrl-C, a
        full disk): the process is killed, the loading call raises LoaderDied."""
        proc = self.proc
        if proc is not None and proc.poll() is None:
            proc.kill()

    def close(self) -> None:
        with self._lock:
            proc = self.proc
            if proc is not None and proc.poll() is None:
                try:
                    _send(proc.stdin, None)
                    proc.wait(timeout=2)
                except (OSError, subprocess.TimeoutExpired):
                    pass
            self._kill()


def _send(f, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(len(data).to_bytes(_HEADER, "little") + data)
    f.flush()


def _receive(f, deadline: float):
    """One message from the pipe `f`, read before `deadline` (time.monotonic()); a
    TimeoutError after it, EOFError if the pipe closes."""
    fd = f.fileno()
    with selectors.DefaultSelector() as sel:
        sel.register(fd, selectors.EVENT_READ)

        def read_exactly(n: int) -> bytearray:
            buf = bytearray(n)
            view, got = memoryview(buf), 0
            while got < n:
                left = deadline - time.monotonic()
                if left <= 0 or not sel.select(left):
                    raise TimeoutError
                k = os.readv(fd, [view[got:]])
                if k == 0:
                    raise EOFError("the loader closed its pipe")
                got += k
            return buf

        n = int.from_bytes(read_exactly(_HEADER), "little")
        if n == 0:
            raise EOFError("an empty message")
        return pickle.loads(read_exactly(n))


_shared: Loader | None = None
_shared_lock = threading.Lock()


def shared_loader() -> Loader:
    """This process's Loader (a Dask worker keeps one across its tasks), closed at exit."""
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = Loader()
            atexit.register(_shared.close)
        return _shared


def serve(memory: int | None = None) -> None:  # pragma: no cover - runs in the child process
    """The child's loop: a path in, its triangles (or the error) out, until None; its
    address space bounded by `memory` bytes first."""
    if memory is not None:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        cap = memory if hard == resource.RLIM_INFINITY else min(memory, hard)
        resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the parent, which kills this
    inp = sys.stdin.buffer
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr, never into the answers
    from ..scene import to_soup  # what work.load_mesh does

    _send(out, "ready")
    while True:
        head = inp.read(_HEADER)
        if len(head) < _HEADER:
            return
        path = pickle.loads(inp.read(int.from_bytes(head, "little")))
        if path is None:
            return
        reply: tuple
        try:
            soup = to_soup(path)
            reply = ("ok", soup.vertices, soup.faces, soup.part_ranges)
        except MemoryError:
            reply = ("error", "MemoryError", "")
        except Exception as e:
            reply = ("error", type(e).__name__, str(e))
        try:
            _send(out, reply)
        except MemoryError:
            _send(out, ("error", "MemoryError", ""))
