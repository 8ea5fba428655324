"""A one-line progress bar with rate and ETA, written to a stream the caller gives.

A dozen lines instead of a tqdm dependency. On a terminal the line is redrawn in place
(at most every ``interval`` seconds); on a pipe or file, one line per 10 % is written, so
logs stay readable. The ETA is the remaining runs over the rate of the runs done in this
session (resumed runs do not count towards the rate).
"""

from __future__ import annotations

import time
from typing import Any, TextIO


def _clock(seconds: float) -> str:
    seconds = round(seconds)
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """Progress of a study: ``start(total, done)``, ``update(record)``, ``close()``."""

    def __init__(self, stream: TextIO, *, width: int = 24, interval: float = 0.2) -> None:
        self.stream = stream
        self.width = width
        self.interval = interval
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.total = self.done = self.failed = self._initial = 0
        self._t0 = self._last = 0.0
        self._last_decile = -1

    def start(self, total: int, done: int = 0) -> None:
        """Begin with ``done`` of ``total`` runs already finished (resumed)."""
        self.total, self.done, self._initial = total, done, done
        self._t0 = time.monotonic()
        self._draw(force=True)

    def update(self, record: dict[str, Any]) -> None:
        """Count one finished run."""
        self.done += 1
        self.failed += record.get("status") == "failed"
        self._draw()

    def close(self) -> None:
        """Draw the final state and end the line."""
        if self.tty:
            self._draw(force=True)
            self.stream.write("\n")
        elif self._last_decile < 10:
            self._draw(force=True)
        self.stream.flush()

    def line(self) -> str:
        """The current progress line."""
        frac = self.done / self.total if self.total else 1.0
        filled = round(frac * self.width)
        elapsed = time.monotonic() - self._t0
        new = self.done - self._initial
        if new > 0 and self.done < self.total:
            eta = _clock(elapsed / new * (self.total - self.done))
        else:
            eta = "--:--" if self.done < self.total else "00:00"
        rate = f"{new / elapsed * 60:.0f} runs/min" if new and elapsed > 0 else "- runs/min"
        fail = f", {self.failed} failed" if self.failed else ""
        return (f"study [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total}"
                f" {frac:4.0%} {_clock(elapsed)} elapsed, ETA {eta}, {rate}{fail}")

    def _draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.tty:
            if force or now - self._last >= self.interval or self.done == self.total:
                self.stream.write("\r" + self.line())
                self.stream.flush()
                self._last = now
            return
        decile = int(10 * self.done / self.total) if self.total else 10
        if force or decile > self._last_decile:
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
            self.stream.flush()
