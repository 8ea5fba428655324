"""The ``closed-loop`` replay mode: the twin's own loop against the log, by statistics.

Two closed loops started alike drift apart sample by sample (noise, an unstable plant),
so they are compared by envelopes and distributions (docs/paper-check.md): the twin runs
its controller from the log's initial state (true if logged, else the onboard estimate)
for the log's duration, with the sensed loop when the log has raw IMU readings (its own
seeded sensor noise) and the true-state loop otherwise (a twin-made true-state table);
the notes say which and why. A log whose initial state is not finite is refused.
Disturbances a field log does not record cannot be replayed; a log made from a scenario
should be compared with the same scenario in the twin.

Statistics, each on the log and on the twin, and their relative difference
``|twin - log| / max(|log|, floor)``:

* ``rms_<angle>``, ``peak_<angle>`` [rad] for roll and pitch;
* ``recovery_<angle>`` [s]: first time after which |angle| stays inside
  max(0.5°, 10 % of its peak) (the run's length if it never does);
* ``envelope_<wheel>`` [rad/s]: the 99th percentile of |speed| of each wheel;
* ``spectral_peak_<angle>`` [Hz]: the frequency of the largest Welch PSD bin above 0.2 Hz.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.signal import welch

from telemetry.replay.events import Events
from telemetry.replay.metrics import Metric, Thresholds
from telemetry.replay.plant import reference_states
from twin import runlog
from twin.params import Params

FLOORS = {"rms": math.radians(0.1), "peak": math.radians(0.1), "recovery": 0.1,
          "envelope": 0.5, "spectral_peak": 0.2}
"""Smallest denominators of the relative differences, per statistic kind (SI)."""


def statistics(t_s: np.ndarray, x: np.ndarray, dt: float) -> dict[str, float]:
    """The closed-loop statistics of one run (module docstring); ``x`` is (n, 6)."""
    out: dict[str, float] = {}
    idx = {s: i for i, s in enumerate(runlog.STATE_NAMES)}
    for a in ("roll", "pitch"):
        y = x[:, idx[a]]
        y = y[np.isfinite(y)]
        if not len(y):
            continue
        out[f"rms_{a}"] = float(np.sqrt(np.mean(y * y)))
        peak = float(np.max(np.abs(y)))
        out[f"peak_{a}"] = peak
        band = max(math.radians(0.5), 0.1 * peak)
        outside = np.flatnonzero(np.abs(y) > band)
        if not len(outside):
            out[f"recovery_{a}"] = 0.0
        else:  # never back inside the band: the whole run
            last = min(int(outside[-1]) + 1, len(y) - 1)
            out[f"recovery_{a}"] = float(t_s[last] - t_s[0])
        if len(y) >= 64:
            f, pxx = welch(y - y.mean(), fs=1.0 / dt, nperseg=min(256, len(y)))
            sel = f > 0.2
            out[f"spectral_peak_{a}"] = float(f[sel][np.argmax(pxx[sel])]) if sel.any() \
                else math.nan
    for w in ("rw_speed", "wheel_speed"):
        y = np.abs(x[:, idx[w]])
        y = y[np.isfinite(y)]
        if len(y):
            out[f"envelope_{w}"] = float(np.percentile(y, 99))
    return out


class ClosedLoopUnavailable(ValueError):
    """The log cannot start a closed-loop comparison; the message is one line."""


def _twin_run(rows: np.ndarray, params: Params, controller: str, seconds: float,
              sensed: bool) -> tuple[np.ndarray, str]:
    x_ref, kind = reference_states(rows, params)
    x0 = x_ref[0]
    if not np.all(np.isfinite(x0)):
        bad = [s for s, v in zip(runlog.STATE_NAMES, x0, strict=True) if not math.isfinite(v)]
        raise ClosedLoopUnavailable(f"closed-loop mode: the logged initial {kind} state is "
                                    f"non-finite in {', '.join(bad)}")
    if sensed:
        from twin.loop import simulate
        from twin.scenario import Initial, Scenario

        i = {s: j for j, s in enumerate(runlog.STATE_NAMES)}
        sc = Scenario(initial=Initial(roll=float(x0[i["roll"]]), pitch=float(x0[i["pitch"]]),
                                      roll_rate=float(x0[i["roll_rate"]]),
                                      pitch_rate=float(x0[i["pitch_rate"]])))
        run = simulate(params, seconds=seconds, controller=controller, scenario=sc)
        return run.rows, "sensed"
    from twin.loop import ClosedLoop

    loop = ClosedLoop(params, controller=controller, sensors="truth", x0=x0)
    try:
        out = [loop.step() for _ in range(round(seconds / params.timing.control_dt))]
    finally:
        loop.close()
    return np.array(out, dtype=runlog.DTYPE), "true-state"


def undisturbed_rows(events: Events | None, n: int) -> int:
    """How many leading rows are before the first disturbance and the fall (all ``n``
    without events): the part of a log an undisturbed twin can be compared with."""
    if events is None:
        return n
    stops = [n]
    if events.fall_row is not None:
        stops.append(events.fall_row)
    if events.disturbed is not None and events.disturbed.any():
        stops.append(int(np.flatnonzero(events.disturbed)[0]))
    return max(1, min(stops))


def run(rows: np.ndarray, params: Params, thresholds: Thresholds, t_s: np.ndarray, *,
        controller: str = "lqr", sensed: bool | None = None, events: Events | None = None
        ) -> tuple[list[Metric], dict[str, np.ndarray], list[str], dict[str, Any]]:
    """Closed-loop mode: metrics, aligned table, notes, extras.

    ``sensed``: run the twin's sensed loop (the log has raw IMU readings) or its
    true-state loop; default: sensed when the first row has a finite onboard estimate.
    With ``events`` (:mod:`telemetry.replay.events`), the statistics cover the rows
    before the first disturbance and the fall, which an undisturbed twin can match; a
    log that fell has no ``recovery_*`` (it never recovered), and
    ``closed_loop.fall_mismatch`` (1 when exactly one of log and twin fell) gates.

    Raises
    ------
    ClosedLoopUnavailable
        The initial state is not finite.
    """
    dt = params.timing.control_dt
    log_fell = events is not None and events.fall_row is not None
    n_cmp = undisturbed_rows(events, len(rows))
    seconds = len(rows) * dt
    if sensed is None:
        sensed = bool(np.all(np.isfinite(runlog.states(rows[:1], "est"))))
    twin_rows, loop_kind = _twin_run(rows, params, controller, seconds, sensed)
    x_log, kind = reference_states(rows, params)
    # compare like with like: the twin's run seen through the same reconstruction
    seen = twin_rows.copy()
    if kind != "true":
        for s in runlog.STATE_NAMES:
            seen[f"true_{s}"] = np.nan
    x_twin, _ = reference_states(seen, params)
    t_twin = np.arange(len(twin_rows)) * dt
    s_log = statistics(t_s[:n_cmp], x_log[:n_cmp], dt)
    s_twin = statistics(t_twin[:n_cmp], x_twin[:n_cmp], dt)
    if log_fell:
        for name in [k for k in s_log if k.startswith("recovery_")]:
            del s_log[name]
    metrics: list[Metric] = []
    for name, v_log in s_log.items():
        v_twin = s_twin.get(name, math.nan)
        kind_name = name.rsplit("_", 2)[0] if name.startswith("spectral") else name.split("_")[0]
        floor = FLOORS.get(kind_name, 1e-9)
        rel = abs(v_twin - v_log) / max(abs(v_log), floor)
        unit = "Hz" if name.startswith("spectral") else (
            "s" if name.startswith("recovery") else ("rad/s" if "speed" in name else "rad"))
        metrics.append(Metric(f"closed_loop.{name}.log", v_log, unit))
        metrics.append(Metric(f"closed_loop.{name}.twin", v_twin, unit))
        metrics.append(thresholds.metric(f"closed_loop.{name}.rel_diff", rel, "-"))
    twin_fell = len(twin_rows) < len(rows)
    metrics.append(thresholds.metric("closed_loop.twin_fell", float(twin_fell), "-"))
    metrics.append(Metric("closed_loop.log_fell", float(log_fell), "-"))
    metrics.append(thresholds.metric("closed_loop.fall_mismatch",
                                     float(twin_fell != log_fell), "-"))
    why = ("the log has raw IMU readings" if sensed else
           "the log has no raw IMU readings to compare a sensed loop with")
    notes = [f"closed loop: twin ({loop_kind} loop, because {why}; controller "
             f"{controller}) from the logged initial {kind} state for {seconds:.2f} s; "
             f"compared on the {kind} state by statistics, not sample by sample"]
    if n_cmp < len(rows):
        notes.append(f"closed loop: statistics over the first {n_cmp * dt:.2f} s, before "
                     + ("the fall" if log_fell and n_cmp == events.fall_row
                        else "the first disturbance")
                     + " (the twin is not disturbed)")
    if log_fell:
        notes.append(f"closed loop: the log fell at {events.fell_at_s:.2f} s, the twin "
                     + ("fell too" if twin_fell else "did not: a failure"))
    n = len(rows)
    table: dict[str, np.ndarray] = {"t_s": t_s, "t_us": rows["t_us"].astype(np.int64),
                                    "seq": rows["seq"].astype(np.int64)}
    for j, s in enumerate(runlog.STATE_NAMES):
        table[f"real.{s}"] = x_log[:, j]
        tw = np.full(n, np.nan)
        m = min(n, len(x_twin))
        tw[:m] = x_twin[:m, j]
        table[f"twin.{s}"] = tw
    return metrics, table, notes, {"twin_rows": twin_rows}
