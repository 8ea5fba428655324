"""The ``estimator`` replay mode: estimator and controller parity on the logged readings.

The logged raw readings (IMU counts, encoder counts), in logged order, go through the
twin's :class:`twin.estimator.Estimator` and controller; the result is compared with the
logged onboard estimate and the logged duties. Single precision (``estimator.float32``
in the parameters) mirrors single-precision firmware.

Start: the twin's loop (and the robot) run the filter for ``estimator.warmup_s`` on the
robot held still before the log starts, on readings that are not logged. So:

* ``warmup_s = 0``: the filter starts from reset at the first row, as the twin's did:
  a twin-made log is reproduced *exactly* (bit for bit in float64);
* otherwise the filter is seeded from the first logged row
  (:meth:`twin.estimator.Estimator.seed`): angles from the logged estimate, gyro biases
  from the first (calibrated) gyro reading minus the logged rates, the encoder speed
  filters from the first counts and logged speeds, and the covariances P by running the
  (data-independent) Riccati recursion for the warm-up's number of updates. Rows after
  the first then match to rounding.

The level calibration (:mod:`telemetry.replay.calibration`: from the log's header, or
the twin's own for a twin-made table) is applied first, as the onboard estimator did.

Mismatch is reported per channel as max and RMS |twin - log| and the first row where
it exceeds the channel's threshold. Only the channels the log carried are compared (a
firmware that logs its angles but no rates: the rates are rebuilt from the gyro to seed
the filter, :mod:`telemetry.replay.rebuild`, and not compared). A twin value that is
non-finite where the log's is finite makes the channel's max and RMS infinite: a filter
that blew up never passes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from telemetry.replay.calibration import Calibration
from telemetry.replay.metrics import Metric, Thresholds
from twin import runlog
from twin.params import Params

UNITS = {"rw_speed": "rad/s", "roll": "rad", "roll_rate": "rad/s",
         "wheel_speed": "rad/s", "pitch": "rad", "pitch_rate": "rad/s"}


class ParityUnavailable(RuntimeError):
    """The log lacks what the estimator replay needs."""


def replay_estimator(rows: np.ndarray, params: Params, controller: str = "lqr",
                     init: str = "auto", calibration: Calibration | None = None
                     ) -> tuple[np.ndarray, np.ndarray, str]:
    """``(estimates (n, 6), duties (n, 2), init used)`` from the logged readings.

    ``init``: ``"reset"``, ``"log"`` (seed from the first row) or ``"auto"`` (reset when
    ``estimator.warmup_s`` is 0, else log). ``calibration``: the level calibration the
    log's estimator applied (None: no offsets).

    Raises
    ------
    ParityUnavailable
        The twin has no estimator, or the log has no readings or estimates.
    """
    try:
        from twin.controllers import make_controller
        from twin.estimator import Estimator
    except ImportError as exc:
        raise ParityUnavailable(f"the twin has no estimator ({exc})") from None
    if not len(rows):
        raise ParityUnavailable("empty log")
    x_log = runlog.states(rows, "est")
    if not np.all(np.isfinite(x_log[0])):
        bad = [f"est_{s}" for s, v in zip(runlog.STATE_NAMES, x_log[0], strict=True)
               if not math.isfinite(v)]
        raise ParityUnavailable(f"the onboard estimate at row 0 is non-finite in "
                                f"{', '.join(bad)} (neither logged nor rebuilt): "
                                "estimator replay needs it to seed the filter")
    if init == "auto":
        init = "reset" if params.estimator.warmup_s == 0 else "log"
    est = Estimator(params)
    if calibration is not None:
        calibration.apply(est)
    ctrl = make_controller(controller, params)
    n = len(rows)
    x = np.full((n, 6), np.nan)
    u = np.full((n, 2), np.nan)
    imu = np.column_stack([rows[f"imu_{a}"] for a in runlog.IMU_AXES])
    enc_rw, enc_wh = rows["enc_rw"], rows["enc_wheel"]
    first = 0
    if init == "log":
        n_warm = round(params.estimator.warmup_s / params.timing.control_dt)
        est.seed(x_log[0], imu[0], int(enc_rw[0]), int(enc_wh[0]), updates=n_warm + 1)
        x[0] = x_log[0]
        u[0] = np.asarray(ctrl(x_log[0]), dtype=float)
        first = 1
    for i in range(first, n):
        x[i] = est.update(imu[i], int(enc_rw[i]), int(enc_wh[i]))
        u[i] = np.asarray(ctrl(x[i]), dtype=float)
    return x, u, init


def parity_metrics(x_twin: np.ndarray, u_twin: np.ndarray, rows: np.ndarray,
                   thresholds: Thresholds, compare: Sequence[str] | None = None
                   ) -> tuple[list[Metric], list[str]]:
    """max_abs, rms and first_divergence (row index, -1 none) per channel.

    ``compare``: the state names whose logged estimate is compared (default all); the
    duties are compared when logged (any finite value).
    """
    out: list[Metric] = []
    notes: list[str] = []
    x_log = runlog.states(rows, "est")
    u_log = np.column_stack([rows[n] for n in runlog.INPUT_NAMES])
    compare = runlog.STATE_NAMES if compare is None else tuple(compare)
    chans = [(f"estimator.{s}", x_twin[:, j], x_log[:, j], UNITS[s])
             for j, s in enumerate(runlog.STATE_NAMES) if s in compare]
    chans += [(f"controller.{s}", u_twin[:, j], u_log[:, j], "-")
              for j, s in enumerate(runlog.INPUT_NAMES) if np.isfinite(u_log[:, j]).any()]
    for name, a, b, unit in chans:
        logged = np.isfinite(b)
        blown = logged & ~np.isfinite(a)
        d = np.abs(a - b)
        ok = np.isfinite(d)
        if blown.any():
            mx = rms = math.inf
            notes.append(f"{name}: the twin's value is non-finite in {int(blown.sum())} "
                         f"rows, first at row {int(np.flatnonzero(blown)[0])}")
        else:
            mx = float(np.max(d[ok])) if ok.any() else math.nan
            rms = float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() else math.nan
        m = thresholds.metric(f"{name}.max_abs", mx, unit)
        out.append(m)
        out.append(thresholds.metric(f"{name}.rms", rms, unit))
        tol = m.threshold
        first = -1
        if tol is not None:
            over = np.flatnonzero(logged & ~(d <= tol))
            first = int(over[0]) if len(over) else -1
            if first >= 0:
                notes.append(f"{name}: first beyond {tol:g} {unit} at row {first} "
                             f"(t_us {int(rows['t_us'][first])})")
        out.append(Metric(f"{name}.first_divergence", float(first), "row"))
    return out, notes


def calibration_note(calibration: Calibration | None, params: Params) -> str:
    """One line on the level calibration a replay applies."""
    if calibration is None:
        if params.estimator.calibration_s > 0:
            return ("calibration: none in the log; replayed without level offsets (the "
                    "twin's loop calibrates for estimator.calibration_s = "
                    f"{params.estimator.calibration_s:g} s: expect angle and rate offsets)")
        return "calibration: none (estimator.calibration_s = 0)"
    lvl = np.degrees(calibration.level_offset)
    gyr = np.degrees(calibration.gyro_offset)
    return (f"calibration ({calibration.source}): level roll {lvl[0]:+.3f} deg, pitch "
            f"{lvl[1]:+.3f} deg; gyro zero rate x {gyr[0]:+.3f} deg/s, y {gyr[1]:+.3f} deg/s")


def run(rows: np.ndarray, params: Params, thresholds: Thresholds, t_s: np.ndarray, *,
        controller: str = "lqr", calibration: Calibration | None = None,
        compare: Sequence[str] | None = None
        ) -> tuple[list[Metric], dict[str, np.ndarray], list[str], dict[str, Any]]:
    """Estimator mode: metrics, aligned table, notes, extras (``compare``:
    :func:`parity_metrics`)."""
    x, u, init = replay_estimator(rows, params, controller, calibration=calibration)
    metrics, notes = parity_metrics(x, u, rows, thresholds, compare)
    if compare is not None and set(compare) != set(runlog.STATE_NAMES):
        skipped = [s for s in runlog.STATE_NAMES if s not in compare]
        notes.append("estimator: not compared (not in the log): " + ", ".join(skipped))
    prec = "float32" if params.estimator.float32 else "float64"
    notes.insert(0, f"estimator: {prec}, controller {controller}, "
                 + ("started from reset at row 0" if init == "reset" else
                    "seeded from the logged estimate at row 0 (warm-up not logged)"))
    notes.insert(1, calibration_note(calibration, params))
    table: dict[str, np.ndarray] = {"t_s": t_s, "t_us": rows["t_us"].astype(np.int64),
                                    "seq": rows["seq"].astype(np.int64)}
    for j, s in enumerate(runlog.STATE_NAMES):
        table[f"real.{s}"] = rows[f"est_{s}"].astype(float)
        table[f"twin.{s}"] = x[:, j]
    for j, s in enumerate(runlog.INPUT_NAMES):
        table[f"real.{s}"] = rows[s].astype(float)
        table[f"twin.{s}"] = u[:, j]
    return metrics, table, notes, {
        "init": init, "calibration": None if calibration is None else calibration.to_json()}
