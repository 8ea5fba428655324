"""The reference state rebuilt offline: an RTS smoother over the whole log.

The firmware's estimate is causal and ignores the IMU's own accelerations (the
accelerometer reads specific force, ``twin.imu``), so on a moving robot its angles are
off by a good fraction of a degree. A replay sees the whole log, so it can do better:
per tilt axis, the raw gyro, accelerometer and encoder readings go through a Kalman
filter and Rauch–Tung–Striebel smoother (:mod:`telemetry.replay.rts`) on the twin's
own linearized model with the logged duties as known inputs
(:mod:`telemetry.replay.axismodel`). Each contiguous segment of the log (no time step
other than the control period, finite duties) is smoothed on its own.

:func:`smooth_reference` returns the rebuilt states; :func:`estimate_metrics` reports
how far the onboard estimate is from them (``reference.est_vs_smoothed.*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from telemetry.replay.align import contiguous_segments
from telemetry.replay.axismodel import AXES, AxisModel, SmootherSettings, axis_model
from telemetry.replay.calibration import Calibration
from telemetry.replay.rts import rts_smooth
from twin import runlog
from twin.imu import body_si_per_count
from twin.kinematics import tilt_from_specific_force
from twin.params import Params

_AXIS_STATES = {"roll": ("rw_speed", "roll", "roll_rate"),
                "pitch": ("wheel_speed", "pitch", "pitch_rate")}
_GYRO = {"roll": 0, "pitch": 1}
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
        Whether the log's level calibration was removed from the readings.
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
        (as the firmware's estimator does); None: raw readings, and the smoother
        estimates the offsets from a wider prior.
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
    g = params.robot.gravity
    counts = np.column_stack([rows[f"imu_{a}"] for a in runlog.IMU_AXES]).astype(float)
    si = counts @ body_si_per_count(params.imu, g).T
    tilt = np.array([tilt_from_specific_force(fx, fy, fz) for fx, fy, fz in si[:, :3]])
    rates = si[:, 3:5].copy()
    if calibration is not None:
        tilt = tilt - calibration.level_offset
        rates = rates - calibration.gyro_offset
    duty = np.clip(np.column_stack([rows["duty_rw"], rows["duty_wheel"]]).astype(float),
                   -1.0, 1.0)
    usable = np.all(np.isfinite(duty), axis=1)
    if not np.any(usable):
        raise ReferenceUnavailable("the log has no finite duties to drive the smoother")
    segments = _segments(rows["t_us"], usable, params.timing.control_dt_us)
    states = np.full((n, 6), np.nan)
    std = np.full((n, 6), np.nan)
    bias = np.full((n, 2), np.nan)
    level = np.full((n, 2), np.nan)
    dist = np.full((n, 3), np.nan)
    dist_cols = {"d_roll": 0, "d_wheel": 1, "d_pitch": 2}
    for i, axis in enumerate(AXES):
        model = axis_model(params, axis, calibrated=calibration is not None,
                           settings=settings)
        col, cpr_name = _ENCODER[axis]
        cpr = getattr(params.encoders, cpr_name)
        enc = (rows[col].astype(np.int64).astype(float) + 0.5) * (2.0 * math.pi / cpr)
        u = duty[:, i]
        y = _duty_filter(np.where(usable, u, 0.0), model.keep)
        z = np.column_stack([enc, rates[:, _GYRO[axis]], tilt[:, i]])
        for seg in segments:
            out = _smooth_segment(model, z[seg], u[seg], y[seg],
                                  u[seg.start - 1] if seg.start > 0 and usable[seg.start - 1]
                                  else 0.0)
            for j, name in enumerate(_AXIS_STATES[axis]):
                k = runlog.STATE_NAMES.index(name)
                states[seg, k] = out.x[:, model.index(name)]
                std[seg, k] = out.std[:, model.index(name)]
            bias[seg, i] = out.x[:, model.index("gyro_bias")]
            level[seg, i] = out.x[:, model.index("level_offset")]
            for name, c in dist_cols.items():
                if name in model.states:
                    dist[seg, c] = out.x[:, model.index(name)]
            del j
    return SmoothedReference(states, std, bias, level, dist, tuple(segments),
                             calibration is not None)


def _segments(t_us: np.ndarray, usable: np.ndarray, dt_us: int) -> list[slice]:
    """Contiguous runs of rows with finite duties."""
    out: list[slice] = []
    for seg in contiguous_segments(t_us, dt_us):
        ok = usable[seg]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            out.append(slice(seg.start + int(a), seg.start + int(b)))
    return out


def _duty_filter(u: np.ndarray, keep: float) -> np.ndarray:
    """The duty low-pass output at each row, from 0 at the log's first row
    (``y[k+1] = keep y[k] + (1 − keep) u[k]``; keep from the model's ZOH)."""
    y = np.zeros(len(u))
    for k in range(1, len(u)):
        y[k] = keep * y[k - 1] + (1.0 - keep) * u[k - 1]
    return y


def _smooth_segment(model: AxisModel, z: np.ndarray, u: np.ndarray, y: np.ndarray,
                    u_before: float):
    """One axis over one segment: inputs into the additive terms, prior from row 0."""
    c = np.outer(u, model.G_u) + np.outer(y, model.G_y)
    u_prev = np.concatenate([[u_before], u[:-1]])
    e = np.outer(y, model.D_y) + np.outer(u_prev, model.D_u)
    x0 = model.x0.copy()
    x0[model.index("enc_angle")] = z[0, 0]
    return rts_smooth(model.F, model.Q, model.H, model.R, z, x0, model.P0, c, e)


def estimate_metrics(rows: np.ndarray, ref: SmoothedReference) -> dict[str, dict[str, float]]:
    """RMS and max |onboard estimate − smoothed| per state, over the smoothed rows.

    Returns ``{state: {"rms": ..., "max": ...}}`` in SI units; states without a finite
    logged estimate are left out.
    """
    est = runlog.states(rows, "est").astype(float)
    out: dict[str, dict[str, float]] = {}
    for j, name in enumerate(runlog.STATE_NAMES):
        d = est[:, j] - ref.states[:, j]
        d = d[np.isfinite(d)]
        if len(d):
            out[name] = {"rms": float(np.sqrt(np.mean(d * d))), "max": float(np.max(np.abs(d)))}
    return out
