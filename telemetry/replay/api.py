"""``replay``: one log against the twin, in one of three modes.

* ``plant`` (:mod:`telemetry.replay.plantmode`): k-step-ahead prediction from the logged
  state with the logged duties.
* ``estimator`` (:mod:`telemetry.replay.parity`): the logged raw readings through the
  twin's estimator and controller, compared with the logged estimate and duties.
* ``closed-loop`` (:mod:`telemetry.replay.closedloop`): the twin's own closed loop from
  the log's initial state, compared by envelopes and distributions.

Every mode first applies the log's sensor facts to the parameters
(:meth:`~telemetry.replay.logs.ReplayLog.sensor_params`), rebuilds the columns the log
lacks from its raw measurements (:mod:`telemetry.replay.rebuild`), checks the result
against the log's other signals (:mod:`telemetry.replay.consistency`) and refuses, in
one line, a log it cannot use (:mod:`telemetry.replay.checks`). Then it aligns the log
(:mod:`telemetry.replay.align`): the command-to-motion lag and the clock drift are
metrics of every replay, and the aligned table's ``t_s`` is the drift-corrected time
base.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from telemetry.replay import align, checks, events
from telemetry.replay.consistency import Consistency
from telemetry.replay.logs import ReplayLog
from telemetry.replay.metrics import Thresholds
from telemetry.replay.rebuild import Rebuilt, logged_columns, rebuild
from telemetry.replay.result import MODES, ReplayResult
from twin import runlog
from twin.params import ParameterError, Params


class ReplayError(ValueError):
    """A replay that cannot run at all; the message is one line."""


def encoder_cpr(params: Params, log: ReplayLog) -> int | None:
    """Reaction wheel encoder counts per revolution: the log's sensor fact (its column
    map's ``[sensors]`` or its header), else the parameters'."""
    if "encoders.rw_counts_per_rev" in log.sensors:
        return int(log.sensors["encoders.rw_counts_per_rev"])
    enc = getattr(params, "encoders", None)
    return int(enc.rw_counts_per_rev) if enc is not None else None


def longest_segment(rows: np.ndarray, params: Params) -> slice:
    """The longest run of consecutive control steps (:func:`align.contiguous_segments`)."""
    segs = align.contiguous_segments(rows["t_us"], params.timing.control_dt_us, rows["seq"])
    return max(segs, key=lambda s: s.stop - s.start) if segs else slice(0, 0)


def time_range(log: ReplayLog, start_s: float | None, end_s: float | None) -> ReplayLog:
    """The rows of ``log`` with ``start_s <= t < end_s`` [s since its first row, MCU
    time]; the log itself when neither bound is given.

    Raises
    ------
    ReplayError
        A bound that is not finite, a start before the first row, an empty range, or no
        row inside it.
    """
    if start_s is None and end_s is None:
        return log
    for name, bound in (("--start", start_s), ("--end", end_s)):
        if bound is not None and not math.isfinite(bound):
            raise ReplayError(f"{name} {bound}: not a finite time [s]")
    if start_s is not None and start_s < 0:
        raise ReplayError(f"--start {start_s}: before the log's first row (times are "
                          "seconds after it, from 0)")
    lo = -math.inf if start_s is None else float(start_s)
    hi = math.inf if end_s is None else float(end_s)
    if hi <= lo:
        raise ReplayError(f"--start {start_s} --end {end_s}: not a time range")
    t = log.rows["t_us"].astype(np.int64)
    rel = (t - t[0]) * 1e-6 if len(t) else np.zeros(0)
    keep = (rel >= lo) & (rel < hi)
    if not keep.any():
        span = float(rel[-1]) if len(rel) else 0.0
        raise ReplayError(f"no rows between {lo:g} s and {hi:g} s (the log spans "
                          f"0-{span:.2f} s)")
    return dataclasses.replace(
        log, rows=log.rows[keep],
        host_s=None if log.host_s is None else np.asarray(log.host_s)[keep])


@dataclass
class Prepared:
    """A log made ready for replay or fitting: parameters with its sensor facts, the
    table with the missing columns rebuilt, and what was done (:func:`prepare`)."""

    params: Params
    rows: np.ndarray
    rebuilt: Rebuilt
    notes: list[str]
    consistency: Consistency

    @property
    def warnings(self) -> list[str]:
        """The consistency check's warnings (wrong sign, scale or resolution)."""
        return self.consistency.warnings


STATE_COLUMNS = {kind: [f"{kind}_{s}" for s in runlog.STATE_NAMES] for kind in ("true", "est")}


def prepare(log: ReplayLog, params: Params, mode: str = "plant") -> Prepared:
    """Sensor facts applied, columns rebuilt, consistency checked, log checked.

    Raises
    ------
    ReplayError
        A sensor fact the parameters refuse, a time base that cannot be replayed, or a
        column the mode needs that is neither logged nor rebuildable.
    """
    from telemetry.replay import consistency

    try:
        params, notes = log.sensor_params(params)
    except ParameterError as exc:
        raise ReplayError(f"the log's sensor facts: {exc}") from None
    problem = checks.time_problem(log.rows)
    if problem:
        raise ReplayError(problem)
    calibration = log.calibration_for(params)
    if mode == "estimator" or not log.has_truth:
        rb = rebuild(log.rows, params, logged=log.logged, calibration=calibration)
    else:  # restarted from and scored on the logged true state: nothing to rebuild
        rb = Rebuilt(log.rows, logged_columns(log.rows, log.logged), calibration=calibration)
    rows = rb.rows
    notes = [*notes, rb.columns_note(mode), *rb.notes]
    if log.calibration_missing:
        notes.append(log.calibration_missing)
    if mode == "estimator":
        need = [f"imu_{a}" for a in ("ax", "ay", "az", "gx", "gy")]
        lacking = [c for c in need if c not in rb.logged]
        if lacking:
            raise ReplayError("estimator mode needs the raw IMU counts; the log lacks "
                              + ", ".join(lacking))
        compared = [c for c in STATE_COLUMNS["est"] if c in rb.logged]
        if not compared:
            raise ReplayError("estimator mode needs an onboard estimate to compare with "
                              "(at least one est_* column in the log)")
        columns = STATE_COLUMNS["est"]
    elif log.has_truth:
        columns = [*STATE_COLUMNS["true"], "duty_rw", "duty_wheel"]
    else:
        columns = [*STATE_COLUMNS["est"], "duty_rw", "duty_wheel"]
    if mode == "closed-loop":
        columns = [c for c in columns if not c.startswith("duty")]
    problem = checks.non_finite_problem(rows, columns, rb, f"{mode} mode")
    if problem:
        raise ReplayError(problem)
    agreement = consistency.check(rows, params, rb)
    notes.append(agreement.note())
    return Prepared(params, rows, rb, notes, agreement)


def replay(log: ReplayLog, mode: str, params: Params | None = None,
           thresholds: Thresholds | None = None, *, apply_lag: bool = False,
           max_windows: int | None = None, controller: str = "lqr",
           start_s: float | None = None, end_s: float | None = None,
           reference: str = "auto",
           on_window: Callable[[int, int], None] | None = None) -> ReplayResult:
    """Replay ``log`` against the twin built from ``params`` (module docstring).

    Parameters
    ----------
    apply_lag
        Plant mode: delay the logged duties by the estimated lag (when positive).
    max_windows
        Plant mode: at most this many prediction windows.
    controller
        Estimator and closed-loop modes: the twin's controller by name.
    start_s, end_s
        Replay only the rows in this time range (:func:`time_range`).
    reference
        Plant mode: the state to restart from and score against, one of
        :data:`telemetry.replay.reference.REFERENCES` (``"auto"``: the log's true state,
        else the smoothed state rebuilt from the raw readings).

    Raises
    ------
    ReplayError
        Unknown mode, parameters the twin cannot build, a log the mode cannot use.
    """
    if mode not in MODES:
        raise ReplayError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if max_windows is not None and max_windows < 1:
        raise ReplayError(f"max_windows: at least 1, got {max_windows}")
    params = params or Params()
    thresholds = thresholds or Thresholds()
    log = time_range(log, start_s, end_s)
    if not len(log.rows):
        raise ReplayError("the log has no rows")
    prep = prepare(log, params, mode)
    params, rows = prep.params, prep.rows
    seg = longest_segment(rows, params)
    lag = align.estimate_lag(rows[seg], params, encoder_cpr=encoder_cpr(params, log))
    drift = align.estimate_drift(rows["t_us"], log.host_s)
    t_us = rows["t_us"].astype(np.int64)
    slope = drift.slope if math.isfinite(drift.ppm) else 1.0
    t_s = (t_us - t_us[0]) * 1e-6 * slope
    # a field log (no true state) is gated by the field-log profile, its lag too
    gate = thresholds if log.has_truth else thresholds.measured_profile()
    metrics = [gate.metric("align.lag_ms", lag.lag_ms, "ms"),
               gate.metric("align.drift_ppm", drift.ppm, "ppm")]
    notes: list[str] = [*prep.notes, *(f"WARNING {w}" for w in prep.warnings)]
    if lag.note:
        notes.append(f"lag: {lag.note}")
    else:
        notes.append(f"lag: {lag.lag_ms:+.2f} ms beyond the modelled duty low-pass "
                     f"(cross-correlation peak {lag.peak:.3f}, from the {lag.source} "
                     "wheel speed)")
    if math.isfinite(drift.ppm):
        notes.append(f"clock: MCU runs {drift.ppm:+.1f} ppm against the host "
                     f"({drift.bins} one-second bins)")
    else:
        notes.append("clock: no host receive times in this log; drift not estimated")
    from telemetry.replay.reference import ReferenceUnavailable, replay_reference, try_smooth

    chosen = None
    if mode == "plant":  # its reference smooths the log: the events reuse that
        try:
            chosen = replay_reference(rows, params, reference, prep.rebuilt.calibration)
        except ReferenceUnavailable as exc:
            raise ReplayError(str(exc)) from None
        smoothed = chosen.smoothed
    else:
        smoothed, smoother_note = try_smooth(rows, params, prep.rebuilt.calibration)
        if smoother_note:
            notes.append(smoother_note)
    found = events.detect_events(rows, t_s, params, smoothed)
    notes.append(events.describe(found))
    extra: dict[str, object] = {}
    if mode == "plant":
        from telemetry.replay import plantmode

        delay = lag.lag_us if apply_lag and math.isfinite(lag.lag_us) and lag.lag_us > 0 else 0.0
        if delay:
            notes.append(f"plant: duties delayed by the estimated lag, {delay / 1e3:.2f} ms")
        try:
            m, table, n, pred, rw_balance = plantmode.run(
                rows, params, thresholds, t_s, delay_us=delay, max_windows=max_windows,
                calibration=prep.rebuilt.calibration, rebuilt=prep.rebuilt, events=found,
                reference=reference, chosen=chosen, on_window=on_window)
        except (plantmode.NoWindows, ReferenceUnavailable) as exc:
            raise ReplayError(str(exc)) from None
        extra["prediction"] = pred
        extra["rw_balance"] = rw_balance
    elif mode == "estimator":
        from telemetry.replay import parity

        try:
            m, table, n, ex = parity.run(
                rows, params, thresholds, t_s, controller=controller,
                calibration=prep.rebuilt.calibration,
                compare=[s for s in runlog.STATE_NAMES if f"est_{s}" in prep.rebuilt.logged],
                resolutions=log.resolutions, fell_at_s=found.fell_at_s)
        except parity.ParityUnavailable as exc:
            raise ReplayError(str(exc)) from None
        extra.update(ex)
    else:
        from telemetry.replay import closedloop

        try:
            m, table, n, ex = closedloop.run(rows, params, gate, t_s,
                                             controller=controller,
                                             sensed=_has_readings(prep.rebuilt), events=found)
        except closedloop.ClosedLoopUnavailable as exc:
            raise ReplayError(str(exc)) from None
        extra.update(ex)
    extra["lag"] = lag
    extra["warnings"] = prep.warnings
    info = {"path": log.path, "rows": len(rows), "seconds": float(t_s[-1]) if len(t_s) else 0.0,
            "has_truth": log.has_truth, "decode": log.decode,
            "columns": prep.rebuilt.columns_json(mode), "sensors": dict(log.sensors)}
    return ReplayResult(mode, metrics + m, lag, drift, table, notes + n, extra, info,
                        found.to_json())


def _has_readings(rb: Rebuilt) -> bool:
    """Whether the log has the raw IMU readings a sensed twin loop is compared on."""
    return {"imu_gx", "imu_gy", "imu_ax", "imu_ay", "imu_az"} <= rb.logged
