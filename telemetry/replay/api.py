"""``replay``: one log against the twin, in one of three modes.

* ``plant`` (:mod:`telemetry.replay.plantmode`): k-step-ahead prediction from the logged
  state with the logged duties.
* ``estimator`` (:mod:`telemetry.replay.parity`): the logged raw readings through the
  twin's estimator and controller, compared with the logged estimate and duties.
* ``closed-loop`` (:mod:`telemetry.replay.closedloop`): the twin's own closed loop from
  the log's initial state, compared by envelopes and distributions.

Every mode first aligns the log (:mod:`telemetry.replay.align`): the command-to-motion
lag and the clock drift are metrics of every replay, and the aligned table's ``t_s`` is
the drift-corrected time base.
"""

from __future__ import annotations

import math

import numpy as np

from telemetry.replay import align
from telemetry.replay.logs import ReplayLog
from telemetry.replay.metrics import Thresholds
from telemetry.replay.result import MODES, ReplayResult
from twin.params import Params


class ReplayError(ValueError):
    """A replay that cannot run at all; the message is one line."""


def encoder_cpr(params: Params, log: ReplayLog) -> int | None:
    """Reaction wheel encoder counts per revolution: the parameters', else the header's."""
    enc = getattr(params, "encoders", None)
    if enc is not None:
        return int(enc.rw_counts_per_rev)
    if log.header is not None and "enc_cpr_rw" in log.header.params:
        return int(log.header.params["enc_cpr_rw"])
    return None


def longest_segment(log: ReplayLog, params: Params) -> slice:
    segs = align.contiguous_segments(log.rows["t_us"], params.timing.control_dt_us)
    return max(segs, key=lambda s: s.stop - s.start) if segs else slice(0, 0)


def replay(log: ReplayLog, mode: str, params: Params | None = None,
           thresholds: Thresholds | None = None, *, apply_lag: bool = False,
           max_windows: int | None = None, controller: str = "lqr") -> ReplayResult:
    """Replay ``log`` against the twin built from ``params`` (module docstring).

    Parameters
    ----------
    apply_lag
        Plant mode: delay the logged duties by the estimated lag (when positive).
    max_windows
        Plant mode: at most this many prediction windows.
    controller
        Estimator and closed-loop modes: the twin's controller by name.

    Raises
    ------
    ReplayError
        Unknown mode, parameters the twin cannot build, a log the mode cannot use.
    """
    if mode not in MODES:
        raise ReplayError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    params = params or Params()
    thresholds = thresholds or Thresholds()
    rows = log.rows
    if not len(rows):
        raise ReplayError("the log has no rows")
    seg = longest_segment(log, params)
    lag = align.estimate_lag(rows[seg], params, encoder_cpr=encoder_cpr(params, log))
    drift = align.estimate_drift(rows["t_us"], log.host_s)
    t_us = rows["t_us"].astype(np.int64)
    slope = drift.slope if math.isfinite(drift.ppm) else 1.0
    t_s = (t_us - t_us[0]) * 1e-6 * slope
    metrics = [thresholds.metric("align.lag_ms", lag.lag_ms, "ms"),
               thresholds.metric("align.drift_ppm", drift.ppm, "ppm")]
    notes: list[str] = []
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
    extra: dict[str, object] = {}
    if mode == "plant":
        from telemetry.replay import plantmode

        delay = lag.lag_us if apply_lag and math.isfinite(lag.lag_us) and lag.lag_us > 0 else 0.0
        if delay:
            notes.append(f"plant: duties delayed by the estimated lag, {delay / 1e3:.2f} ms")
        m, table, n, pred = plantmode.run(rows, params, thresholds, t_s, delay_us=delay,
                                          max_windows=max_windows,
                                          calibration=log.calibration)
        extra["prediction"] = pred
    elif mode == "estimator":
        from telemetry.replay import parity

        try:
            m, table, n, ex = parity.run(rows, params, thresholds, t_s, controller=controller,
                                         calibration=log.calibration)
        except parity.ParityUnavailable as exc:
            raise ReplayError(str(exc)) from None
        extra.update(ex)
    else:
        from telemetry.replay import closedloop

        m, table, n, ex = closedloop.run(rows, params, thresholds, t_s, controller=controller)
        extra.update(ex)
    extra["lag"] = lag
    info = {"path": log.path, "rows": len(rows), "seconds": float(t_s[-1]) if len(t_s) else 0.0,
            "has_truth": log.has_truth, "decode": log.decode}
    return ReplayResult(mode, metrics + m, lag, drift, table, notes + n, extra, info)
