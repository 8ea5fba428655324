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

Rows lost between logged ones (a time step of two periods or more) are replaced by a
new seed at the next logged row (:func:`seed_rows`). A log without rate estimates leaves
the filter's bias states at each seed unknown: they are fitted, and then the seed's
wheel speeds, to the logged angles and duties (:func:`fit_seeds`).

The level calibration (:mod:`telemetry.replay.calibration`: from the log's header or
column map, or the twin's own for a twin-made table) is applied first, as the onboard
estimator did.

Mismatch is reported per channel as max and RMS |twin - log| and the first row where
it exceeds the channel's threshold. Only the channels the log carried are compared (a
firmware that logs its angles but no rates: the rates are rebuilt from the gyro to seed
the filter, :mod:`telemetry.replay.rebuild`, and not compared). A twin value that is
non-finite where the log's is finite makes the channel's max and RMS infinite: a filter
that blew up never passes.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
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


SEED_FIT_STEP = 1e-3
"""Probe of the seeded rates [rad/s] for the seed fit's sensitivity (the filter is linear
in its state, so any step gives the same slope)."""


def replay_estimator(rows: np.ndarray, params: Params, controller: str = "lqr",
                     init: str = "auto", calibration: Calibration | None = None,
                     fit_seed_rates: bool = False
                     ) -> tuple[np.ndarray, np.ndarray, str]:
    """``(estimates (n, 6), duties (n, 2), init used)`` from the logged readings.

    ``init``: ``"reset"``, ``"log"`` (seed from the first row) or ``"auto"`` (reset when
    ``estimator.warmup_s`` is 0, else log). ``calibration``: the level calibration the
    log's estimator applied (None: no offsets). ``fit_seed_rates``: the log has no rate
    estimate (the seed's rates were rebuilt from the gyro), so the filter's gyro biases
    at a seed are unknown: they are fitted to the logged angles (:func:`fit_seeds`).

    After lost rows (a time step of two control periods or more: the firmware's filter
    ran on readings that were not logged) the filter is re-seeded from the logged row,
    as at row 0: the lost readings cannot be recovered (interpolating them fails on the
    period-two chatter of a balancing robot's readings).

    Raises
    ------
    ParityUnavailable
        The twin has no estimator, or the log has no readings or estimates.
    """
    try:
        import twin.estimator  # noqa: F401 (a twin without one cannot replay)
        from twin.controllers import make_controller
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
    ctrl = make_controller(controller, params)
    if fit_seed_rates:
        x_log = fit_seeds(rows, params, calibration, x_log, init, ctrl)
    x, u = _run(rows, params, ctrl, calibration, x_log, init)
    return x, u, init


def lost_rows(rows: np.ndarray, params: Params) -> np.ndarray:
    """Per row, how many rows were lost just before it (0 for row 0): the time step in
    control periods, rounded, minus one."""
    dt = np.diff(rows["t_us"].astype(np.int64)) / params.timing.control_dt_us
    return np.concatenate([[0], np.maximum(0, np.rint(dt).astype(np.int64) - 1)])


def seed_rows(rows: np.ndarray, params: Params, init: str) -> np.ndarray:
    """Rows the filter is seeded at from the logged estimate: row 0 (``init="log"``)
    and every row after lost rows."""
    seeds = lost_rows(rows, params) > 0
    seeds[0] = init == "log"
    return np.flatnonzero(seeds)


def _run(rows: np.ndarray, params: Params, ctrl: Any, calibration: Calibration | None,
         x_seed: np.ndarray, init: str) -> tuple[np.ndarray, np.ndarray]:
    """One pass of the estimator and controller over the rows, seeded from
    ``x_seed``'s rows at :func:`seed_rows` (the covariances of the updates until then)."""
    from twin.estimator import Estimator

    est = Estimator(params)
    if calibration is not None:
        calibration.apply(est)
    n = len(rows)
    x = np.full((n, 6), np.nan)
    u = np.full((n, 2), np.nan)
    imu = np.column_stack([rows[f"imu_{a}"] for a in runlog.IMU_AXES])
    enc_rw, enc_wh = rows["enc_rw"], rows["enc_wheel"]
    n_warm = round(params.estimator.warmup_s / params.timing.control_dt)
    updates = n_warm + 1 + np.arange(n) + np.cumsum(lost_rows(rows, params))
    seeds = set(seed_rows(rows, params, init).tolist())
    for i in range(n):
        if i in seeds and np.all(np.isfinite(x_seed[i])):
            est.seed(x_seed[i], imu[i], int(enc_rw[i]), int(enc_wh[i]),
                     updates=int(updates[i]))
            x[i] = x_seed[i]
        else:
            x[i] = est.update(imu[i], int(enc_rw[i]), int(enc_wh[i]))
        u[i] = np.asarray(ctrl(x[i]), dtype=float)
    return x, u


def fit_seeds(rows: np.ndarray, params: Params, calibration: Calibration | None,
              x_log: np.ndarray, init: str, ctrl: Any = None) -> np.ndarray:
    """The estimate with the roll and pitch rates at each seed row (so the filter's
    gyro biases there) fitted to the logged angles.

    A log without rate estimates does not say where the onboard filter's bias states
    were, and a bias error decays slowly (the bias is a random walk). With its gains
    fixed by the data-independent Riccati recursion the filter is linear in its state,
    so between two seeds the replayed angle is ``a0 + s * d`` in the seed's rate change
    ``d``: one probe replay per axis (every seed moved at once: seeds are independent)
    gives the slopes ``s``, and each seed's ``d`` is the least-squares fit of the
    replayed angle to the logged one up to the next seed. With a controller ``ctrl``
    and logged duties, the wheel speeds at each seed (rebuilt from encoder differences,
    not the onboard speed filters' state) are then fitted the same way to the logged
    duties, which are linear in them (``u = -K x``, the speed filters linear).
    """
    def zero(_x: np.ndarray) -> np.ndarray:  # the duties play no part in the angle fit
        return np.zeros(2)

    seeds = seed_rows(rows, params, init)
    if not len(seeds):
        return x_log
    base, _ = _run(rows, params, zero, calibration, x_log, init)
    out = x_log.copy()
    bounds = [*seeds.tolist(), len(rows)]
    for angle, rate in (("roll", "roll_rate"), ("pitch", "pitch_rate")):
        a, r = runlog.STATE_NAMES.index(angle), runlog.STATE_NAMES.index(rate)
        probe = x_log.copy()
        probe[seeds, r] += SEED_FIT_STEP
        moved, _ = _run(rows, params, zero, calibration, probe, init)
        slope = (moved[:, a] - base[:, a]) / SEED_FIT_STEP
        resid = x_log[:, a] - base[:, a]
        for start, stop in itertools.pairwise(bounds):
            s, e = slope[start + 1:stop], resid[start + 1:stop]
            ok = np.isfinite(s) & np.isfinite(e)
            denom = float(np.sum(s[ok] ** 2))
            if denom > 0:
                d = float(np.sum(s[ok] * e[ok]) / denom)
                out[start, r] += d
                if rate == "pitch_rate":  # the ground speed's joint part stays as seeded
                    out[start, runlog.STATE_NAMES.index("wheel_speed")] += d
    u_log = np.column_stack([rows[c] for c in runlog.INPUT_NAMES]).astype(float)
    if ctrl is None or not np.isfinite(u_log).any():
        return out
    return _fit_speed_seeds(rows, params, calibration, out, init, ctrl, u_log, bounds)


def _fit_speed_seeds(rows: np.ndarray, params: Params, calibration: Calibration | None,
                     x_seed: np.ndarray, init: str, ctrl: Any, u_log: np.ndarray,
                     bounds: list[int]) -> np.ndarray:
    """:func:`fit_seeds`' second stage: both wheel speeds at each seed, jointly, to the
    logged duties (a 2-unknown least-squares fit per segment)."""
    _, base = _run(rows, params, ctrl, calibration, x_seed, init)
    speeds = [runlog.STATE_NAMES.index(n) for n in ("rw_speed", "wheel_speed")]
    slopes = []
    for j in speeds:
        probe = x_seed.copy()
        probe[bounds[:-1], j] += SEED_FIT_STEP
        _, moved = _run(rows, params, ctrl, calibration, probe, init)
        slopes.append((moved - base) / SEED_FIT_STEP)
    out = x_seed.copy()
    resid = u_log - base
    for start, stop in itertools.pairwise(bounds):
        seg = slice(start, stop)
        a = np.column_stack([sl[seg].ravel() for sl in slopes])
        b = resid[seg].ravel()
        ok = np.all(np.isfinite(a), axis=1) & np.isfinite(b)
        if ok.sum() < 2 or np.linalg.matrix_rank(a[ok]) < 2:
            continue
        d = np.linalg.lstsq(a[ok], b[ok], rcond=None)[0]
        for j, dj in zip(speeds, d, strict=True):
            out[start, j] += float(dj)
    return out


def parity_metrics(x_twin: np.ndarray, u_twin: np.ndarray, rows: np.ndarray,
                   thresholds: Thresholds, compare: Sequence[str] | None = None,
                   resolutions: Mapping[str, float] | None = None,
                   duties_until: int | None = None
                   ) -> tuple[list[Metric], list[str]]:
    """max_abs, rms and first_divergence (row index, -1 none) per channel.

    ``compare``: the state names whose logged estimate is compared (default all); the
    duties are compared when logged (any finite value). ``resolutions``: run-log column
    -> its print step in run-log units (a column map's ``resolution``); a channel's
    gates are widened by half of it, the most a printed value differs from the value
    the firmware computed (printf rounds to nearest). ``duties_until``: compare the
    duties only before this row (the log's fall: a firmware then stops its motors, which
    is not its controller).
    """
    resolutions = resolutions or {}
    out: list[Metric] = []
    notes: list[str] = []
    x_log = runlog.states(rows, "est")
    u_log = np.column_stack([rows[n] for n in runlog.INPUT_NAMES]).astype(float)
    if duties_until is not None:
        u_log[duties_until:] = np.nan
    compare = runlog.STATE_NAMES if compare is None else tuple(compare)
    chans = [(f"estimator.{s}", x_twin[:, j], x_log[:, j], UNITS[s], f"est_{s}")
             for j, s in enumerate(runlog.STATE_NAMES) if s in compare]
    chans += [(f"controller.{s}", u_twin[:, j], u_log[:, j], "-", s)
              for j, s in enumerate(runlog.INPUT_NAMES) if np.isfinite(u_log[:, j]).any()]
    widened = []
    for name, a, b, unit, column in chans:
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
        half_step = resolutions.get(column, 0.0) / 2.0
        m = _widened(thresholds.metric(f"{name}.max_abs", mx, unit), half_step)
        out.append(m)
        out.append(_widened(thresholds.metric(f"{name}.rms", rms, unit), half_step))
        if half_step and m.threshold is not None:
            widened.append(f"{name} {half_step:.3g} {unit}")
        tol = m.threshold
        first = -1
        if tol is not None:
            over = np.flatnonzero(logged & ~(d <= tol))
            first = int(over[0]) if len(over) else -1
            if first >= 0:
                notes.append(f"{name}: first beyond {tol:g} {unit} at row {first} "
                             f"(t_us {int(rows['t_us'][first])})")
        out.append(Metric(f"{name}.first_divergence", float(first), "row"))
    if widened:
        notes.append("parity gates widened by half the log's print step: "
                     + ", ".join(widened))
    return out, notes


def _widened(metric: Metric, by: float) -> Metric:
    """``metric`` with its (at most) threshold raised by ``by``."""
    if not by or metric.threshold is None:
        return metric
    return dataclasses.replace(metric, threshold=metric.threshold + by)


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
        compare: Sequence[str] | None = None, resolutions: Mapping[str, float] | None = None,
        fell_at_s: float | None = None
        ) -> tuple[list[Metric], dict[str, np.ndarray], list[str], dict[str, Any]]:
    """Estimator mode: metrics, aligned table, notes, extras (``compare``,
    ``resolutions``: :func:`parity_metrics`; ``fell_at_s`` [s on ``t_s``]: the log's
    fall, after which the duties are not compared)."""
    unlogged_rates = compare is not None and not {"roll_rate", "pitch_rate"} <= set(compare)
    x, u, init = replay_estimator(rows, params, controller, calibration=calibration,
                                  fit_seed_rates=unlogged_rates)
    fall_row = None if fell_at_s is None else int(np.searchsorted(t_s, fell_at_s))
    metrics, notes = parity_metrics(x, u, rows, thresholds, compare, resolutions, fall_row)
    if fall_row is not None:
        notes.append(f"controller: duties compared before the fall only (rows 0-{fall_row - 1})")
    seeds = seed_rows(rows, params, init)
    if len(seeds) > 1 or unlogged_rates:
        notes.append(f"estimator: seeded at {len(seeds)} row(s) (row 0 and after lost rows)"
                     + ("; seed rates and wheel speeds fitted to the logged angles and duties"
                        " (the log has no rate estimate)" if unlogged_rates else ""))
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
