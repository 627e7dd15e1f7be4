"""The progress display of a run: a one-line bar on stderr, and the stored rows it counts.

``planboot run``, ``reproduce`` and ``ablate`` refresh it whenever a row is stored; its ETA counts
from where the display started (a resumed run's earlier work does not skew it).
"""

from __future__ import annotations

import math
import sys
import time


class Progress:
    """A one-line progress display on stderr (rewritten in place on a terminal)."""

    def __init__(self, total: int, label: str, stream=None):
        self.total = total
        self.label = label
        self.stream = sys.stderr if stream is None else stream  # (the stderr of now, not of import time)
        self.t0 = time.monotonic()
        self.tty = self.stream.isatty()
        self._last_print = -1.0
        self._last_n = -1
        self._w0: float | None = None

    def update(self, n: int, extra: str = "", work_done: float | None = None) -> None:
        """``n`` of ``total`` iterations stored. ``work_done`` (0..1, default n / total) is the
        fraction of the expected work done, for the ETA when iterations differ in cost; it counts
        from where this display started, so a resumed run's ETA is not skewed by earlier work."""
        now = time.monotonic() - self.t0
        frac = n / self.total if self.total else 1.0
        w = frac if work_done is None else work_done
        if self._w0 is None:
            self._w0 = w
        if n == self._last_n:
            return
        if not self.tty and n < self.total and now - self._last_print < 10.0:
            return
        self._last_print, self._last_n = now, n
        eta = (now / (w - self._w0) * (1.0 - w)) if w > self._w0 else float("nan")
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        line = f"{self.label} [{bar}] {n}/{self.total} iterations  {now:6.0f}s elapsed"
        if n < self.total and math.isfinite(eta):
            line += f"  ~{eta:.0f}s left"
        if extra:
            line += f"  {extra}"
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def plural(k: int, word: str) -> str:
    """``'1 seed'``, ``'3 seeds'``: a count and its word, for progress and log lines."""
    return f"{k} {word}{'' if k == 1 else 's'}"


def stored_rows(runs) -> list[dict]:
    """The stored rows that belong to the given (experiment, store) pairs (what progress counts)."""
    return [
        r
        for exp, store in runs
        for r in store.rows()
        if r["task"] == exp.task.name
        and r["init"] in exp.inits
        and r["seed"] in exp.seeds_of(r["init"])
        and r["iteration"] <= exp.iterations
    ]


def count_rows(runs) -> int:
    """How many rows :func:`stored_rows` finds (what the progress display shows)."""
    return len(stored_rows(runs))
