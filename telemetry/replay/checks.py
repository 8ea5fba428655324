"""Why a log cannot be replayed: one line naming the column, the rows or the time base.

Each function returns the problem as one sentence, or None when there is none; the
replay and the fit turn it into their one-line error (exit 2 on the command line).
"""

from __future__ import annotations

import numpy as np

from telemetry.replay.align import contiguous_segments
from telemetry.replay.rebuild import Rebuilt
from twin import runlog
from twin.params import Params


def time_problem(rows: np.ndarray) -> str | None:
    """Too few rows, a constant clock, or a clock that runs backwards."""
    n = len(rows)
    if n < 2:
        return f"the log has {n} row{'s' if n != 1 else ''}: too short to replay"
    d = np.diff(rows["t_us"].astype(np.int64))
    if np.all(d == 0):
        return f"time does not advance: t_us is {int(rows['t_us'][0])} in every row"
    back = int(np.count_nonzero(d < 0))
    if back * 2 >= len(d):
        return (f"time runs backwards in {back} of {len(d)} steps (from row "
                f"{int(np.flatnonzero(d < 0)[0]) + 1}): not a forward MCU clock")
    return None


def non_finite_problem(rows: np.ndarray, columns: list[str], rebuilt: Rebuilt,
                       what: str) -> str | None:
    """The first of ``columns`` that is non-finite in every row, named with where it
    should have come from; ``what`` says what needs it."""
    for c in columns:
        v = rows[c]
        if np.isfinite(v).any():
            continue
        if c in rebuilt.logged:
            where = "logged, but NaN or inf in all rows"
        else:
            where = "not in the log, and " + (
                next((n for n in rebuilt.notes if n.startswith("cannot rebuild")),
                     "nothing to rebuild it from"))
        return f"{what} needs {c}: {where}"
    return None


def no_window_problem(rows: np.ndarray, params: Params, state: np.ndarray, steps: int,
                      rebuilt: Rebuilt) -> str:
    """Why no prediction window of ``steps`` periods could be formed (for the message
    when there are none): no segment long enough, or the column that is non-finite."""
    dt_us = params.timing.control_dt_us
    segs = contiguous_segments(rows["t_us"], dt_us, rows["seq"])
    longest = max((s.stop - s.start for s in segs), default=0)
    window_ms = steps * dt_us / 1000
    if longest <= steps:
        return (f"no usable window: the longest contiguous segment has {longest} rows, "
                f"a {window_ms:g} ms window needs {steps + 1} (segments split where the time "
                "step is <= 0 or >= 1.5 control periods, or seq does not advance)")
    names = [*(f"reference {s}" for s in runlog.STATE_NAMES), "duty_rw", "duty_wheel"]
    values = np.column_stack([state, rows["duty_rw"], rows["duty_wheel"]])
    bad = ~np.isfinite(values)
    j = int(np.argmax(bad.sum(axis=0)))
    col = names[j]
    source = col.removeprefix("reference ")
    column = f"est_{source}" if col.startswith("reference") else col
    first = int(np.flatnonzero(bad[:, j])[0]) if bad[:, j].any() else -1
    origin = ("logged" if column in rebuilt.logged else
              f"rebuilt from {rebuilt.rebuilt[column]}" if column in rebuilt.rebuilt
              else "not in the log and not rebuilt")
    return (f"no usable window of {window_ms:g} ms: {col} ({column}, {origin}) is "
            f"non-finite in {int(bad[:, j].sum())} of {len(rows)} rows, first at row {first}")
