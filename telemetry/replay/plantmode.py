"""The ``plant`` replay mode: k-step prediction metrics and the aligned table."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from telemetry.replay import balance, checks, plant, sensorcmp
from telemetry.replay.calibration import Calibration
from telemetry.replay.events import Events
from telemetry.replay.metrics import Metric, Thresholds, error_stats
from telemetry.replay.rebuild import Rebuilt
from telemetry.replay.reference import ReplayReference, reference_metrics, replay_reference
from twin import runlog
from twin.params import Params

UNITS = {"rw_speed": "rad/s", "roll": "rad", "roll_rate": "rad/s",
         "wheel_speed": "rad/s", "pitch": "rad", "pitch_rate": "rad/s"}
STAT_UNITS = {"rmse": None, "max": None, "bias": None, "fit_pct": "%"}


class NoWindows(ValueError):
    """Not one prediction window could be formed; the message says why."""


def plant_metrics(pred: plant.PlantPrediction, thresholds: Thresholds,
                  horizons_ms: tuple[int, ...] = plant.HORIZONS_MS) -> list[Metric]:
    """Per channel and horizon: rmse, max, bias, fit_pct (``plant.<state>.h<ms>ms.<stat>``)."""
    out: list[Metric] = []
    steps_all = plant.horizon_steps(horizons_ms, pred.control_dt_us)
    for h_ms, steps in zip(horizons_ms, steps_all, strict=True):
        if steps >= pred.predicted.shape[1]:
            continue
        err, inc = plant.prediction_errors(pred, steps)
        for j, name in enumerate(runlog.STATE_NAMES):
            st = error_stats(err[:, j], inc[:, j])
            for stat, value in st.items():
                unit = STAT_UNITS[stat] or UNITS[name]
                out.append(thresholds.metric(f"plant.{name}.h{h_ms}ms.{stat}", value, unit))
    return out


def aligned_table(rows: np.ndarray, pred: plant.PlantPrediction, t_s: np.ndarray,
                  params: Params, readings: tuple[np.ndarray, np.ndarray] | None = None,
                  x_ref: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One row per log row: ``real.*`` logged, ``twin.*`` the window's prediction.

    ``window`` is the window a row's twin values come from (-1: none) and ``k_steps``
    how many control periods after that window's restart the row is. ``readings``,
    the logged (n, 4) and twin (W, H + 1, 4) sensor readings of
    :func:`telemetry.replay.sensorcmp.sensor_metrics`, add ``real.``/``twin.`` columns
    ``gyro_x``, ``gyro_y`` [counts] and ``enc_rw``, ``enc_wheel`` [count increments].
    ``x_ref``: the ``real.*`` states (default :func:`telemetry.replay.plant.reference_states`).
    """
    n = len(rows)
    if x_ref is None:
        x_ref, _ = plant.reference_states(rows, params)
    table: dict[str, np.ndarray] = {"t_s": t_s, "t_us": rows["t_us"].astype(np.int64),
                                    "seq": rows["seq"].astype(np.int64)}
    for j, s in enumerate(runlog.STATE_NAMES):
        table[f"real.{s}"] = x_ref[:, j]
    for name in ("duty_rw", "duty_wheel", "torque_rw", "torque_wheel"):
        table[f"real.{name}"] = rows[name].astype(float)
    twin = np.full((n, 6), np.nan)
    sens = np.full((n, 4), np.nan)
    tq = np.full((n, 2), np.nan)
    window = np.full(n, -1, dtype=np.int64)
    kk = np.full(n, -1, dtype=np.int64)
    steps = pred.predicted.shape[1] - 1
    for w, s in enumerate(pred.starts):
        last = w == len(pred.starts) - 1
        for k in range(steps + 1 if last else steps):
            i = s + k
            if i >= n or (window[i] >= 0 and k == steps):
                continue
            twin[i] = pred.predicted[w, k]
            if readings is not None:
                sens[i] = readings[1][w, k]
            if k < steps:
                tq[i] = pred.torques[w, k]
            window[i] = w
            kk[i] = k
    for j, s in enumerate(runlog.STATE_NAMES):
        table[f"twin.{s}"] = twin[:, j]
    table["twin.torque_rw"], table["twin.torque_wheel"] = tq[:, 0], tq[:, 1]
    if readings is not None:
        for j, ch in enumerate(sensorcmp.CHANNELS):
            table[f"real.{ch}"] = readings[0][:, j]
            table[f"twin.{ch}"] = sens[:, j]
    table["window"] = window
    table["k_steps"] = kk
    return table


DISTURBED_PREFIX = "disturbed."
"""Metrics of the windows that span a disturbance: ``disturbed.plant.…``,
``disturbed.sensors.…``; no default threshold matches them (report only)."""


def subset(pred: plant.PlantPrediction, keep: np.ndarray) -> plant.PlantPrediction:
    """The windows ``keep`` (bool per window) of a prediction."""
    def pick(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[keep]

    return dataclasses.replace(
        pred, starts=pred.starts[keep], predicted=pred.predicted[keep],
        reference=pred.reference[keep], torques=pred.torques[keep],
        omega_body=pick(pred.omega_body), joint_angles=pick(pred.joint_angles))


def window_kinds(pred: plant.PlantPrediction, events: Events, n_rows: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per window: ``(disturbed, fallen)``, whether its rows touch a disturbance, or the
    fall or anything after it (:mod:`telemetry.replay.events`)."""
    steps = pred.predicted.shape[1] - 1
    disturbed = np.zeros(len(pred.starts), dtype=bool)
    fallen = np.zeros(len(pred.starts), dtype=bool)
    mask = events.disturbed if events.disturbed is not None else np.zeros(n_rows, bool)
    for w, s in enumerate(pred.starts):
        stop = int(s) + steps + 1
        fallen[w] = events.fall_row is not None and stop > events.fall_row
        disturbed[w] = bool(mask[int(s):stop].any())
    return disturbed & ~fallen, fallen


def run(rows: np.ndarray, params: Params, thresholds: Thresholds, t_s: np.ndarray, *,
        delay_us: float = 0.0, max_windows: int | None = None, stride: int | None = None,
        calibration: Calibration | None = None, rebuilt: Rebuilt | None = None,
        events: Events | None = None, reference: str = "auto",
        chosen: ReplayReference | None = None,
        on_window: Callable[[int, int], None] | None = None,
        ) -> tuple[list[Metric], dict[str, np.ndarray], list[str], plant.PlantPrediction,
                   dict[str, Any]]:
    """Plant replay of a whole log: metrics, aligned table, notes, the raw prediction,
    and the reaction wheel's momentum balance (:mod:`telemetry.replay.balance`: its
    ``--json`` object; its metrics and note line are with the others).

    ``calibration``: the log's level calibration, removed from the logged gyro counts in
    the sensor comparison (:mod:`telemetry.replay.sensorcmp`) and from the readings the
    reference smoother uses. ``rebuilt``: what :func:`telemetry.replay.rebuild.rebuild`
    did to ``rows`` (for the reason when no window can be formed). ``events``: windows
    that span a disturbance are scored apart (:data:`DISTURBED_PREFIX`), windows that
    reach the fall are left out of every metric. ``reference``: the state to restart
    from and score against (:func:`telemetry.replay.reference.replay_reference`;
    ``"auto"``: the true state, else the smoothed one); ``chosen``: that reference
    already picked (with these rows, parameters, ``reference`` and ``calibration``),
    instead of picking it again. ``on_window``: called with
    (windows done, windows in all) as the windows run (a progress bar).

    Raises
    ------
    NoWindows
        Not one window: the message names the short segments or the non-finite column.
    telemetry.replay.reference.ReferenceUnavailable
        A forced ``reference`` the log cannot give.
    """
    ref = chosen if chosen is not None else replay_reference(rows, params, reference,
                                                             calibration)
    full = plant.predict(rows, params, delay_us=delay_us, max_windows=max_windows,
                         stride=stride, reference=(ref.states, ref.kind),
                         on_window=on_window)
    if not len(full.starts):
        from telemetry.replay.rebuild import logged_columns

        rb = rebuilt if rebuilt is not None else Rebuilt(rows, logged_columns(rows))
        raise NoWindows(checks.no_window_problem(rows, params, ref.states,
                                                 full.predicted.shape[1] - 1, rb))
    pred, pred_disturbed = full, None
    event_notes: list[str] = []
    if events is not None:
        disturbed, fallen = window_kinds(full, events, len(rows))
        pred = subset(full, ~disturbed & ~fallen)
        pred_disturbed = subset(full, disturbed) if disturbed.any() else None
        if disturbed.any() or fallen.any():
            event_notes.append(f"events: {int(disturbed.sum())} windows span a disturbance "
                               f"(scored apart as {DISTURBED_PREFIX}*, not gated), "
                               f"{int(fallen.sum())} reach the fall (left out)")
    notes = [f"plant: {len(pred.starts)} windows of {max(plant.HORIZONS_MS)} ms, restarted "
             f"from the logged {pred.reference_kind} state; "
             f"{pred.simulated_s / pred.wall_s if pred.wall_s else float('inf'):.1f}x real "
             "time"]
    skipped = {k: v for k, v in pred.skipped.items() if v}
    if skipped:
        notes.append("plant: windows not formed: " + ", ".join(
            f"{k} {v}" for k, v in skipped.items()))
    if pred.reference_kind == "est":
        notes.append("plant: the log has no true state and no encoder resolution; the "
                     "twin restarts from and is scored on the onboard estimate, whose own "
                     "error and lag are in the metrics")
    elif pred.reference_kind == "smoothed":
        notes.append("plant: the reference is the smoothed state (an RTS smoother on the "
                     "twin's linearized model over the raw gyro, accelerometer and encoder "
                     "readings, with the logged duties as inputs; docs/replay.md)")
    elif pred.reference_kind == "measured":
        notes.append("plant: no true state in the log; the reference is rebuilt from the "
                     "measurements (central-difference encoder speeds, estimated angles "
                     "and rates)")
    notes += event_notes
    if pred.reference_kind == "smoothed":
        thresholds = thresholds.smoothed_profile()
    elif pred.reference_kind != "true":
        thresholds = thresholds.measured_profile()
    metrics = plant_metrics(pred, thresholds)
    metrics.append(thresholds.metric("plant.windows", float(len(pred.starts)), "-"))
    logged = rebuilt.logged if rebuilt is not None else None
    metrics += [thresholds.metric(*m) for m in reference_metrics(rows, ref, logged)]
    bm, bnotes, bjson = balance.balance(
        rows, params, thresholds, calibration=calibration, logged=logged,
        fall_row=events.fall_row if events is not None else None)
    metrics += bm
    notes += bnotes
    if ref.note:
        notes.append(ref.note)
    readings = None
    if _has_readings(rows):
        sm, logged, twin = sensorcmp.sensor_metrics(rows, pred, params, thresholds,
                                                    calibration)
        metrics += sm
        readings = (logged, twin)
    if pred_disturbed is not None:
        metrics += [_disturbed(m, thresholds)
                    for m in plant_metrics(pred_disturbed, thresholds)]
        if _has_readings(rows):
            sm, _, _ = sensorcmp.sensor_metrics(rows, pred_disturbed, params, thresholds,
                                                calibration)
            metrics += [_disturbed(m, thresholds) for m in sm]
        notes.append("sensors: twin gyro (body rates x nominal scale) and encoder "
                     "increments vs the logged raw readings; gyro "
                     + (f"corrected by the zero-rate offsets ({calibration.source})"
                           if calibration is not None
                        else "uncorrected (no calibration known: offsets show as bias)"))
    return (metrics, aligned_table(rows, pred, t_s, params, readings, ref.states), notes,
            pred, bjson)


def _disturbed(m: Metric, thresholds: Thresholds) -> Metric:
    """The same number under the disturbed name, gated by whatever threshold matches
    that name (none by default)."""
    return thresholds.metric(DISTURBED_PREFIX + m.name, m.value, m.unit)


def _has_readings(rows: np.ndarray) -> bool:
    """Whether the log has raw IMU and encoder readings (a sensed or field log)."""
    if not len(rows):
        return False
    est = runlog.states(rows, "est")
    # a true-state twin log has zero readings and NaN estimates
    return bool(np.all(np.isfinite(est[0]))) or bool(np.any(rows["imu_gx"] != 0))
