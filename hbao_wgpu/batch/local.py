"""The local runner: one Renderer (one device) for the whole run.

* a *loader thread* reads and validates the next mesh (within the item time limit)
  while the GPU works on the current one;
* the *main thread* uploads each mesh once and renders its views (all wgpu calls
  stay on this thread), one item queued on the GPU while the previous is read back;
* a *writer thread* writes the files atomically and then appends the manifest
  record, so "ok in the manifest" implies "files whole".
"""

from __future__ import annotations

import queue
import threading
import time

from ..framing import frame_bounds
from .work import base_record, collect_one, err, finish_record, submit_one, timed_load

_DONE = object()


class LocalRun:
    def __init__(self, jobs, cfg, renderer, record, throttle_s=0.0, queue_size=8, item_timeout_s=None):
        self.jobs, self.cfg, self.renderer, self.record = jobs, cfg, renderer, record
        self.throttle_s, self.item_timeout_s = throttle_s, item_timeout_s
        self.stop = threading.Event()
        self.load_q: queue.Queue = queue.Queue(maxsize=2)
        self.write_q: queue.Queue = queue.Queue(maxsize=max(1, queue_size))
        self.errors: list = []
        self.pending: list = []  # at most one item queued on the GPU and not read back yet

    def run(self) -> None:
        """Render every job; raises the first error of a thread (a full disk, a bug)."""
        lt = threading.Thread(target=self._loader, name="hbao-batch-loader", daemon=True)
        wt = threading.Thread(target=self._writer, name="hbao-batch-writer", daemon=True)
        lt.start()
        wt.start()
        try:
            while not self.stop.is_set():
                try:
                    x = self.load_q.get(timeout=0.2)
                except queue.Empty:
                    continue
                if x is _DONE:
                    break
                self._render_job(*x)
        finally:
            self._flush_pending()  # the last queued item (also when interrupted: it is already rendered)
            self._drain_writer(wt)
            self.stop.set()
            if self.item_timeout_s is not None and lt.is_alive():
                from .loader import shared_loader

                shared_loader().abort()  # a load in progress stops with the run (loader.py)
            lt.join(timeout=5)
        if self.errors:
            raise self.errors[0]

    def _put(self, q, x) -> bool:
        while not self.stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return True
            except queue.Full:
                pass
        return False

    def _loader(self):
        try:
            for job in self.jobs:
                if not self._put(self.load_q, (job, *timed_load(job.mesh, self.item_timeout_s))):
                    return
        except BaseException as e:  # pragma: no cover - a bug, surfaced in the main thread
            self.errors.append(e)
        finally:
            self._put(self.load_q, _DONE)

    def _writer(self):
        while True:
            x = self.write_q.get()
            if x is _DONE:
                return
            try:
                rec, item, done = x
                fatal = None
                if done is not None:
                    rec, fatal = finish_record(rec, item, done, self.cfg)
                self.record(rec)
                if fatal is not None:
                    raise fatal
            except BaseException as e:
                self.errors.append(e)
                self.stop.set()
                return

    def _fail(self, rec, item, what: str, e: BaseException):
        rec["error"] = f"{what}: {err(e)}"
        self._put(self.write_q, (rec, item, None))

    def _render_job(self, job, loaded, load_ms):
        """Upload a loaded mesh (`loaded`: the mesh or its load error) and queue its items."""
        gm = framed = None
        load_err = loaded if isinstance(loaded, Exception) else None
        if load_err is None:
            try:
                gm = self.renderer.upload(loaded)
                framed = frame_bounds(loaded)  # what orbit views frame, and a 'scene' radius's size
            except Exception as e:
                load_err = e
        for item in job.items:
            if self.stop.is_set():
                break
            rec = base_record(item, self.cfg)
            rec["load_ms"] = load_ms
            if load_err is not None:
                self._fail(rec, item, "loading mesh", load_err)
                continue
            try:
                cam, pend = submit_one(self.renderer, gm, framed, item, self.cfg)
            except Exception as e:
                self._fail(rec, item, "rendering", e)
                continue
            # The GPU now works on this item while the previous one is read back.
            self._flush_pending()
            self.pending[:] = [(rec, item, cam, pend)]
            if self.throttle_s > 0:
                time.sleep(self.throttle_s)

    def _flush_pending(self):
        for rec, item, cam, pend in self.pending:
            try:
                done = collect_one(cam, pend, self.cfg)
            except Exception as e:
                self._fail(rec, item, "rendering", e)
                continue
            self._put(self.write_q, (rec, item, done))
        self.pending.clear()

    def _drain_writer(self, wt):
        """Let the writer finish what was rendered (those items then count as done),
        unless it died."""
        while wt.is_alive():
            try:
                self.write_q.put(_DONE, timeout=0.1)
                break
            except queue.Full:
                pass
        wt.join()
