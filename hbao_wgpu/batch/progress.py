"""Progress of a batch: a tqdm bar on a terminal, plain log lines otherwise."""

from __future__ import annotations

import sys
import time


class Progress:
    """tqdm bar (items/s, ETA) when the stream is a terminal; plain log lines
    otherwise; nothing when quiet."""

    def __init__(self, total: int, quiet: bool = False, stream=None, desc: str = "batch"):
        self.total, self.quiet, self.desc = total, quiet, desc
        self.stream = stream or sys.stdout
        self.n = self.failed = 0
        self.t0 = time.perf_counter()
        self._last = 0.0
        self.bar = None
        if not quiet and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="item", file=self.stream, dynamic_ncols=True)

    def log(self, msg: str):
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.write(msg, file=self.stream)
        else:
            print(msg, file=self.stream, flush=True)

    def update(self, ok: bool):
        self.n += 1
        self.failed += not ok
        if self.bar is not None:
            self.bar.update(1)
            if self.failed:
                self.bar.set_postfix(failed=self.failed, refresh=False)
        elif not self.quiet:
            now = time.perf_counter()
            if self.n == self.total or now - self._last >= 5.0 or self.n % max(1, self.total // 10) == 0:
                self._last = now
                self._line(now)

    def _line(self, now: float):
        el = now - self.t0
        rate = self.n / el if el > 0 else float("nan")
        eta = (self.total - self.n) / rate if rate > 0 else float("nan")
        print(
            f"{self.desc}: {self.n}/{self.total} items ({100 * self.n / max(self.total, 1):.0f}%), "
            f"{rate:.2f} items/s, ETA {eta:.0f} s, {self.failed} failed",
            file=self.stream,
            flush=True,
        )

    def close(self):
        if self.bar is not None:
            self.bar.close()
