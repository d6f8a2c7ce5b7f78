"""The one progress bar of every long command, on stderr.

On a terminal the bar is redrawn in place; into a pipe or a log file it
writes a plain line at each quarter and at the end (five lines, not one per
step and no carriage returns).
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """``label [######......] done/total  elapsed, time left  note`` on stderr.

    Parameters
    ----------
    label : str
        What is counted (``fig7``, ``detecting``).
    total : int
        Steps in all (a count that turns out larger is kept as given: the
        bar ends at :meth:`finish`).
    stream : text stream, optional
        Default ``sys.stderr`` (looked up when the bar is made).
    """

    WIDTH = 30

    def __init__(self, label: str, total: int, stream: TextIO | None = None) -> None:
        self.label, self.total, self.done = label, max(int(total), 1), 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._quarter = -1
        self._ended = False

    def update(self, done: int, note: str = "", total: int | None = None) -> None:
        """Show ``done`` steps of ``total`` (given here where the caller learns it late); at ``done >= total``
        the line ends."""
        if total is not None:
            self.total = max(int(total), 1)
        self.done = int(done)
        if self._ended:
            return
        last = self.done >= self.total
        el = time.perf_counter() - self.t0
        if self.tty:
            k = int(self.WIDTH * min(self.done, self.total) / self.total)
            left = el / self.done * (self.total - self.done) if 0 < self.done < self.total else 0.0
            self.stream.write(f"\r{self.label} [{'#' * k:<{self.WIDTH}}] {self.done}/{self.total} "
                              f"{el:5.1f} s, {left:4.0f} s left {note:<24}" + ("\n" if last else ""))
        else:
            quarter = 4 * min(self.done, self.total) // self.total
            if quarter == self._quarter and not last:
                return
            self._quarter = quarter
            self.stream.write(f"{self.label}: {self.done}/{self.total} ({el:.1f} s){' ' + note if note else ''}\n")
        self.stream.flush()
        self._ended = last

    def track(self, done: int, total: int) -> None:
        """:meth:`update` as a ``progress(done, total)`` callback (the library's long calls take one)."""
        self.update(done, total=total)

    def step(self, k: int = 1, note: str = "") -> None:
        """``k`` more steps done."""
        self.update(self.done + k, note)

    def finish(self, note: str = "") -> None:
        """End the line where the count ended (a total that was an estimate)."""
        if not self._ended:
            self.total = max(self.done, 1)
            self.update(self.total, note)
