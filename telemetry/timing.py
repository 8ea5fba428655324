"""Timestamp irregularities of a log: what its MCU clock did between control steps.

A firmware timestamps each row with its own clock, often ``millis()``. Between rows one
control period P should pass; what else happens is counted here, interval by interval
(d = t[i+1] - t[i]):

* ``reversals``: d <= 0 (the clock went back or repeated a value);
* ``gaps``: d is at least :data:`GAP_PERIODS` periods (``missing_rows``: how many
  periods are missing);
* ``jitter``: d is off P by more than :data:`REGULAR_TOLERANCE` and the next interval
  makes up for it (d + d' within tolerance of 2P): one row stamped late or early;
* ``steps``: d is off P by more than the tolerance but not a gap, and is
  not made up for: the clock itself stepped, (an 11 ms interval in a 10 ms loop).

Replay cuts a log into segments at gaps and reversals only, not at jitter or a step
(:func:`telemetry.replay.align.contiguous_segments`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

REGULAR_TOLERANCE = 0.01
"""An interval within ±1 % of the period (at least 1 µs) is regular."""
GAP_PERIODS = 1.5
"""An interval of this many periods or more is a gap (rows missing)."""
FIRST_ROWS = 5
"""How many row indices of each kind are kept for the report."""


@dataclass(frozen=True)
class TimestampReport:
    """Counts of each irregularity (module docstring) and the first rows they follow."""

    period_us: int
    intervals: int
    reversals: int
    gaps: int
    missing_rows: int
    jitter: int
    steps: int
    first_rows: dict[str, list[int]]

    def to_json(self) -> dict[str, Any]:
        return {"period_us": self.period_us, "intervals": self.intervals,
                "reversals": self.reversals, "gaps": self.gaps,
                "missing_rows": self.missing_rows, "jitter": self.jitter,
                "steps": self.steps, "first_rows": self.first_rows}


def nominal_period_us(t_us: np.ndarray) -> int:
    """The log's control period [µs]: the median positive interval (0 for < 2 rows)."""
    d = np.diff(np.asarray(t_us, dtype=np.int64))
    d = d[d > 0]
    return int(np.median(d)) if len(d) else 0


def timestamp_report(t_us: np.ndarray, period_us: int | None = None) -> TimestampReport:
    """Count the irregularities of a log's timestamps [µs] against ``period_us`` (default:
    :func:`nominal_period_us`)."""
    t = np.asarray(t_us, dtype=np.int64)
    p = int(period_us) if period_us else nominal_period_us(t)
    d = np.diff(t)
    if p <= 0 or not len(d):
        return TimestampReport(p, len(d), int(np.sum(d <= 0)), 0, 0, 0, 0, {})
    tol = max(1.0, REGULAR_TOLERANCE * p)
    reversal = d <= 0
    periods = np.rint(d / p)
    gap = ~reversal & (d >= GAP_PERIODS * p)
    off = ~reversal & ~gap & (np.abs(d - p) > tol)
    pair = np.zeros(len(d), dtype=bool)
    pair[:-1] = np.abs(d[:-1] + d[1:] - 2 * p) <= tol
    jitter = np.zeros(len(d), dtype=bool)
    i = 0
    while i < len(d):  # a late row makes two off intervals that sum to 2P: count it once
        if off[i] and pair[i] and i + 1 < len(d) and off[i + 1]:
            jitter[i] = True
            i += 2
            continue
        i += 1
    covered = jitter.copy()
    covered[1:] |= jitter[:-1]
    step = off & ~covered
    kinds = {"reversals": reversal, "gaps": gap, "jitter": jitter, "steps": step}
    first = {k: [int(j) + 1 for j in np.flatnonzero(m)[:FIRST_ROWS]] for k, m in kinds.items()
             if m.any()}
    missing = int(np.sum(np.maximum(periods[gap], 2) - 1))
    return TimestampReport(p, len(d), int(reversal.sum()), int(gap.sum()), missing,
                           int(jitter.sum()), int(step.sum()), first)
