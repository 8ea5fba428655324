"""The reference state rebuilt offline: an RTS smoother over the whole log.

The firmware's estimate is causal and ignores the IMU's own accelerations (the
accelerometer reads specific force, ``twin.imu``), so on a moving robot its angles are
off by a good fraction of a degree. A replay sees the whole log, so it can do better:
per tilt axis, the raw gyro, accelerometer and encoder readings go through a Kalman
filter and Rauch–Tung–Striebel smoother (:mod:`telemetry.replay.rts`) on the twin's
own linearized model with the logged duties as known inputs
(:mod:`telemetry.replay.axismodel`). Each contiguous segment of the log (as the plant
windows', :func:`telemetry.replay.align.contiguous_segments`) with finite duties is
smoothed on its own.

:func:`smooth_reference` returns the rebuilt states; :func:`replay_reference` picks plant
replay's reference (the true state, the smoothed one, or the older rebuilds) and
:func:`reference_metrics` reports how far the onboard estimate is from the smoothed
state (``reference.est_vs_smoothed.*``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from telemetry.replay.align import contiguous_segments
from telemetry.replay.axismodel import AXES, AxisModel, SmootherSettings, axis_models
from telemetry.replay.calibration import Calibration
from telemetry.replay.events import duty_at_period_starts
from telemetry.replay.rebuild import accel_tilt, gyro_body_rates
from telemetry.replay.rts import Smoothed, rts_smooth
from twin import runlog
from twin.params import Params

_AXIS_STATES = {"roll": ("rw_speed", "roll", "roll_rate"),
                "pitch": ("wheel_speed", "pitch", "pitch_rate")}
_ENCODER = {"roll": ("enc_rw", "rw_counts_per_rev"), "pitch": ("enc_wheel",
                                                                "wheel_counts_per_rev")}


@dataclass(frozen=True)
class SmoothedReference:
    """The smoothed state of every log row.

    Attributes
    ----------
    states
        (n, 6) in :data:`twin.runlog.STATE_NAMES` order [rad, rad/s]; NaN outside the
        smoothed segments.
    std
        (n, 6) smoothed standard deviations, same order.
    gyro_bias
        (n, 2) smoothed gyro zero-rate bias (x, y) left after the calibration [rad/s].
    level_offset
        (n, 2) smoothed accelerometer level offset (roll, pitch) [rad].
    disturbance
        (n, 3) smoothed generalized disturbance forces on φ, θw and ψ [N m].
    segments
        The row slices smoothed.
    calibrated
        Whether a level calibration (not an estimated one) was removed from the readings.
    """

    states: np.ndarray
    std: np.ndarray
    gyro_bias: np.ndarray
    level_offset: np.ndarray
    disturbance: np.ndarray
    segments: tuple[slice, ...]
    calibrated: bool


class ReferenceUnavailable(ValueError):
    """The log lacks what the smoother needs (readings, duties); one-line message."""


def has_readings(rows: np.ndarray) -> bool:
    """Whether the log has raw IMU readings (a true-state twin log has all zeros)."""
    return bool(len(rows)) and any(bool(np.any(rows[f"imu_{a}"] != 0))
                                   for a in runlog.IMU_AXES)


def smooth_reference(rows: np.ndarray, params: Params,
                     calibration: Calibration | None = None,
                     settings: SmootherSettings | None = None) -> SmoothedReference:
    """Rebuild the state of every row from the raw readings and duties (module docstring).

    Parameters
    ----------
    rows
        Run-log table with ``imu_*``, ``enc_*``, ``duty_*`` and ``t_us``.
    params
        The twin's parameters: model, sensor scales and noise, encoder resolution.
    calibration
        The log's level calibration, removed from the gyro and accelerometer readings
        (as the firmware's estimator does); None: raw readings. Without one, or with an
        estimated one (source ``"estimated"``), the smoother estimates the offsets from
        the sensor's bias spread.
    settings
        The model's tuning (:class:`telemetry.replay.axismodel.SmootherSettings`).

    Raises
    ------
    ReferenceUnavailable
        No IMU readings, or no finite duties.
    """
    if not has_readings(rows):
        raise ReferenceUnavailable("the log has no raw IMU readings to smooth")
    n = len(rows)
    tilt = accel_tilt(rows, params)
    rates = gyro_body_rates(rows, params)
    if calibration is not None:
        tilt = tilt - calibration.level_offset
        rates = rates - calibration.gyro_offset
    # an estimated calibration (no header, telemetry.replay.rebuild) centres the readings
    # but is no better than the sensor's spread
    calibrated = calibration is not None and calibration.source != "estimated"
    duty = np.clip(np.column_stack([rows["duty_rw"], rows["duty_wheel"]]).astype(float),
                   -1.0, 1.0)
    usable = np.all(np.isfinite(duty), axis=1)
    if not np.any(usable):
        raise ReferenceUnavailable("the log has no finite duties to drive the smoother")
    segments = _segments(rows["t_us"], rows["seq"], usable, params.timing.control_dt_us)
    models = list(axis_models(params, calibrated=calibrated, settings=settings).values())
    system = _BlockSystem(models)
    z = np.column_stack([_measurements(rows, params, axis, rates, tilt) for axis in AXES])
    u = np.where(usable[:, None], duty, 0.0)
    # the motors' filtered duty at each row, from rest at the log's first row (the twin's
    # own actuator low-pass; a motor without one passes the previous duty, unused)
    y = duty_at_period_starts(u, params)
    x = np.full((n, system.dim), np.nan)
    sd = np.full((n, system.dim), np.nan)
    for seg in segments:
        # the duties the segment's first reading saw: none at the log's start (motors
        # off), unknown after a break (then the segment's first)
        before = u[seg.start] if seg.start > 0 else np.zeros(2)
        out = system.smooth(z[seg], u[seg], y[seg], before)
        x[seg], sd[seg] = out.x, out.std
    cols = [system.column(axis, s) for axis in AXES for s in _AXIS_STATES[axis]]
    order = [runlog.STATE_NAMES.index(s) for axis in AXES for s in _AXIS_STATES[axis]]
    states = np.full((n, 6), np.nan)
    std = np.full((n, 6), np.nan)
    states[:, order], std[:, order] = x[:, cols], sd[:, cols]

    def pick(names: list[tuple[str, str]]) -> np.ndarray:
        return x[:, [system.column(axis, state) for axis, state in names]]

    return SmoothedReference(
        states, std,
        pick([("roll", "gyro_bias"), ("pitch", "gyro_bias")]),
        pick([("roll", "level_offset"), ("pitch", "level_offset")]),
        pick([("roll", "d_roll"), ("pitch", "d_wheel"), ("pitch", "d_pitch")]),
        tuple(segments), calibrated)


def _measurements(rows: np.ndarray, params: Params, axis: str, rates: np.ndarray,
                  tilt: np.ndarray) -> np.ndarray:
    """(n, 3) encoder angle [rad], calibrated gyro rate [rad/s], accelerometer tilt [rad]
    of one axis (the order of :data:`telemetry.replay.axismodel.MEASUREMENTS`)."""
    col, cpr_name = _ENCODER[axis]
    cpr = getattr(params.encoders, cpr_name)
    counts = rows[col].astype(np.int64)
    if len(counts) > 1 and np.all(counts == counts[0]):
        # a count that never changes was not logged (a table's integer columns default
        # to 0): no encoder measurement, the model and the duties carry the wheel
        enc = np.full(len(counts), np.nan)
    else:
        # a count c means an angle in [c, c + 1) counts (twin.encoders.encoder_count)
        enc = (counts.astype(float) + 0.5) * (2.0 * math.pi / cpr)
    i = AXES.index(axis)
    return np.column_stack([enc, rates[:, i], tilt[:, i]])


class _BlockSystem:
    """Both axes' models as one block-diagonal system (they never couple), so each
    smoother step is one set of small matrix products instead of two."""

    def __init__(self, models: list[AxisModel]) -> None:
        self.models = models
        self.F = scipy.linalg.block_diag(*[m.F for m in models])
        self.Q = scipy.linalg.block_diag(*[m.Q for m in models])
        self.H = scipy.linalg.block_diag(*[m.H for m in models])
        self.R = scipy.linalg.block_diag(*[m.R for m in models])
        self.P0 = scipy.linalg.block_diag(*[m.P0 for m in models])
        self.x0 = np.concatenate([m.x0 for m in models])
        self.offsets = np.cumsum([0] + [len(m.states) for m in models])
        self.dim = int(self.offsets[-1])

    def column(self, axis: str, state: str) -> int:
        """Position of an axis's state in the combined state."""
        i = AXES.index(axis)
        return int(self.offsets[i]) + self.models[i].index(state)

    def smooth(self, z: np.ndarray, u: np.ndarray, y: np.ndarray, u_before: np.ndarray
               ) -> Smoothed:
        """One segment: duties ``u`` (n, 2), filter outputs ``y`` (n, 2), the duties of
        the row before (the sensors' first reading sees them); prior from row 0."""
        u_prev = np.vstack([u_before, u[:-1]])
        c = np.column_stack([np.outer(u[:, i], m.G_u) + np.outer(y[:, i], m.G_y)
                             for i, m in enumerate(self.models)])
        e = np.column_stack([np.outer(y[:, i], m.D_y) + np.outer(u_prev[:, i], m.D_u)
                             for i, m in enumerate(self.models)])
        x0 = self.x0.copy()
        for i, axis in enumerate(AXES):
            first = z[0, 3 * i]
            x0[self.column(axis, "enc_angle")] = first if np.isfinite(first) else 0.0
        blocks = [slice(int(a), int(b)) for a, b in itertools.pairwise(self.offsets)]
        return rts_smooth(self.F, self.Q, self.H, self.R, z, x0, self.P0, c, e, blocks)


def _segments(t_us: np.ndarray, seq: np.ndarray, usable: np.ndarray, dt_us: int
              ) -> list[slice]:
    """Contiguous runs of rows (:func:`telemetry.replay.align.contiguous_segments`, as
    the plant windows) with finite duties."""
    out: list[slice] = []
    for seg in contiguous_segments(t_us, dt_us, seq):
        ok = usable[seg]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            out.append(slice(seg.start + int(a), seg.start + int(b)))
    return out


REFERENCES: tuple[str, ...] = ("auto", "true", "smoothed", "measured", "est")
"""Reference states plant replay can restart from and score against (:func:`replay_reference`)."""


@dataclass(frozen=True)
class ReplayReference:
    """The state a replay restarts from and scores against, and the smoothed state.

    Attributes
    ----------
    states
        (n, 6) reference states, :data:`twin.runlog.STATE_NAMES` order.
    kind
        ``"true"``, ``"smoothed"``, ``"measured"`` or ``"est"``.
    smoothed
        The smoothed state when the log has readings to smooth (also when it is not the
        reference), else None.
    note
        Why the smoother could not run, if it could not; else None.
    """

    states: np.ndarray
    kind: str
    smoothed: SmoothedReference | None
    note: str | None = None


def try_smooth(rows: np.ndarray, params: Params, calibration: Calibration | None = None,
               settings: SmootherSettings | None = None
               ) -> tuple[SmoothedReference | None, str | None]:
    """:func:`smooth_reference` when the log has raw readings: ``(smoothed, None)``;
    ``(None, None)`` without readings; ``(None, note)`` when the smoother could not run
    (the note says why)."""
    if not has_readings(rows):
        return None, None
    try:
        return smooth_reference(rows, params, calibration, settings), None
    except (ReferenceUnavailable, np.linalg.LinAlgError) as exc:
        return None, f"smoother: {exc}"


def replay_reference(rows: np.ndarray, params: Params, choice: str = "auto",
                     calibration: Calibration | None = None,
                     settings: SmootherSettings | None = None) -> ReplayReference:
    """Pick the plant replay's reference state.

    ``choice``: ``"auto"`` (default) the log's true state when it has one, else the
    smoothed state (:func:`smooth_reference`) when it has raw readings, else what
    :func:`telemetry.replay.plant.reference_states` rebuilds (``"measured"``: encoder
    central differences and the onboard estimate; or ``"est"``). ``"true"``,
    ``"smoothed"``, ``"measured"`` (ignoring a true state) and ``"est"`` (the onboard
    estimate as logged) force one.

    Raises
    ------
    ReferenceUnavailable
        An unknown choice, or a forced reference the log cannot give.
    """
    from telemetry.replay.plant import reference_states

    if choice not in REFERENCES:
        raise ReferenceUnavailable(f"reference: expected one of {', '.join(REFERENCES)}, "
                                   f"got {choice!r}")
    smoothed, note = try_smooth(rows, params, calibration, settings)
    true = runlog.states(rows, "true")
    has_truth = bool(len(true)) and bool(np.all(np.isfinite(true)))
    if choice == "true" or (choice == "auto" and has_truth):
        if not has_truth:
            raise ReferenceUnavailable("reference true: the log has no true state")
        return ReplayReference(true, "true", smoothed, note)
    if choice == "smoothed" or (choice == "auto" and smoothed is not None):
        if smoothed is None:
            raise ReferenceUnavailable("reference smoothed: " + (
                note or "the log has no raw IMU readings to smooth"))
        return ReplayReference(smoothed.states, "smoothed", smoothed, note)
    if choice == "est":
        return ReplayReference(runlog.states(rows, "est").astype(float), "est", smoothed, note)
    x, kind = reference_states(_without_truth(rows), params)
    return ReplayReference(x, kind, smoothed, note)


def _without_truth(rows: np.ndarray) -> np.ndarray:
    """A copy of the table with the true state NaN (as a field log has it)."""
    out = rows.copy()
    for s in runlog.STATE_NAMES:
        out[f"true_{s}"] = np.nan
    return out


def reference_metrics(rows: np.ndarray, ref: ReplayReference,
                      logged: Collection[str] | None = None) -> list[tuple[str, float, str]]:
    """``(name, value, unit)`` of how far the onboard estimate (and, in a log with a
    true state, the smoothed state) is from the smoothed state (the truth):
    ``reference.est_vs_smoothed.<state>.{rms,max}`` and
    ``reference.smoothed_vs_true.<state>.{rms,max}``, SI units. Empty without a smoothed
    state. ``logged``: the columns the log carried; an ``est_*`` column rebuilt by the
    replay (:mod:`telemetry.replay.rebuild`) is not the firmware's estimate and is left
    out."""
    if ref.smoothed is None:
        return []
    out: list[tuple[str, float, str]] = []
    est = runlog.states(rows, "est").astype(float)
    if logged is not None:
        for j, name in enumerate(runlog.STATE_NAMES):
            if f"est_{name}" not in logged:
                est[:, j] = np.nan
    pairs = [("est_vs_smoothed", est)]
    true = runlog.states(rows, "true")
    if np.all(np.isfinite(true)):
        pairs.append(("smoothed_vs_true", true))
    for label, other in pairs:
        for name, stats in _differences(other - ref.smoothed.states).items():
            unit = "rad" if name in ("roll", "pitch") else "rad/s"
            for stat, value in stats.items():
                out.append((f"reference.{label}.{name}.{stat}", value, unit))
    return out


def _differences(d: np.ndarray) -> dict[str, dict[str, float]]:
    """RMS and max |d| per state column over its finite rows (states without any left
    out)."""
    out: dict[str, dict[str, float]] = {}
    for j, name in enumerate(runlog.STATE_NAMES):
        col = d[:, j][np.isfinite(d[:, j])]
        if len(col):
            out[name] = {"rms": float(np.sqrt(np.mean(col * col))),
                         "max": float(np.max(np.abs(col)))}
    return out
