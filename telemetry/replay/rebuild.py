"""Rebuild what a replay needs from the raw measurements a firmware logged.

A firmware prints what is cheap: often its angle estimate and the raw sensor counts,
rarely rates or wheel speeds. The replay needs the onboard-estimate columns
``est_*`` (plant and closed-loop modes restart and score from them; estimator mode
seeds its filter from them), so each one the log lacks is rebuilt, with the log's own
scales and signs (the column map's ``sign`` and ``[sensors]``, applied to the
parameters before this runs):

* **rates** ``est_roll_rate``, ``est_pitch_rate`` from the gyro counts ``imu_gx``,
  ``imu_gy``: counts / ``imu.gyro_lsb_per_rad_s``, rotated by the IMU mounting into the
  body frame, minus the zero-rate offset. The offset comes from the log's calibration
  (the header's ``cal_gyro_*``), else from a still segment of the log (both encoders
  unchanged and the gyro inside its noise for :data:`STILL_S`), else it is estimated:
  the mean of gyro rate minus the derivative of the logged angle estimate (the
  estimate's derivative is the bias-corrected rate on average), or, without a logged
  angle, the log's median rate (a balancing robot's mean rate is zero).
* **wheel speeds** ``est_rw_speed``, ``est_wheel_speed`` from encoder count differences
  (central, ``encoders.*_counts_per_rev``); the travel wheel's ground speed adds the
  pitch rate (the encoder counts the joint, relative to the body).
* **angles** ``est_roll``, ``est_pitch`` when the log has no onboard estimate: the
  twin's own :class:`twin.estimator.Estimator` run over the logged accelerometer and
  gyro counts (and encoders), with the calibration found above.

A column the log carries is used as logged, never replaced. What was used and what
rebuilt is returned (:class:`Rebuilt`), for the replay's notes and its ``--json``.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np

from telemetry.replay.calibration import Calibration
from twin import runlog
from twin.imu import body_from_sensor
from twin.params import Params

STILL_S = 0.5
"""Shortest still segment that gives a gyro zero-rate offset [s]."""
STILL_NOISE_SIGMAS = 4.0
"""A still segment's gyro counts stay within this many noise sigmas of their median."""

MODE_READS: dict[str, tuple[str, ...]] = {
    "plant": ("t_us", "seq", "duty_rw", "duty_wheel", *(f"true_{s}" for s in
              runlog.STATE_NAMES), "est_roll", "est_pitch", "est_roll_rate",
              "est_pitch_rate", "enc_rw", "enc_wheel", *(f"imu_{a}" for a in
              runlog.IMU_AXES)),
    "estimator": ("t_us", "seq", *(f"imu_{a}" for a in runlog.IMU_AXES), "enc_rw",
                  "enc_wheel", *(f"est_{s}" for s in runlog.STATE_NAMES), "duty_rw",
                  "duty_wheel"),
    "closed-loop": ("t_us", "seq", *(f"true_{s}" for s in runlog.STATE_NAMES),
                    *(f"est_{s}" for s in runlog.STATE_NAMES), "enc_rw", "enc_wheel",
                    "imu_gx", "imu_gy"),
}
"""Run-log columns each replay mode reads when the log has them (docs/replay.md)."""

_ACCEL = ("imu_ax", "imu_ay", "imu_az")
_GYRO = ("imu_gx", "imu_gy")


def logged_columns(rows: np.ndarray, known: Collection[str] | None = None) -> frozenset[str]:
    """The columns a log carries: ``known`` when the source says (a column map's
    targets), else every float column with a finite value and every integer column
    with a non-zero value (a source fills what it lacks with NaN and 0)."""
    if known is not None:
        return frozenset(known)
    out = {"t_us", "seq"}
    for c in runlog.COLUMNS:
        v = rows[c.name]
        floats = c.dtype.startswith("f")
        if (floats and np.isfinite(v).any()) or (not floats and np.any(v != 0)):
            out.add(c.name)
    return frozenset(out)


@dataclass
class Rebuilt:
    """A table with the missing ``est_*`` columns rebuilt, and what was done.

    Attributes
    ----------
    rows
        A copy of the log's table, missing ``est_*`` columns filled where possible.
    logged
        Columns the log carried.
    rebuilt
        Column name -> what it was rebuilt from (one phrase).
    calibration
        The log's calibration, or (when it had none and the rates were rebuilt) the
        estimated one (source ``"estimated"``), or None.
    notes
        How the gyro offset was found, and anything that could not be rebuilt.
    """

    rows: np.ndarray
    logged: frozenset[str]
    rebuilt: dict[str, str] = field(default_factory=dict)
    calibration: Calibration | None = None
    notes: list[str] = field(default_factory=list)

    def used(self, mode: str) -> list[str]:
        """Logged columns the mode reads (and the rebuild read), in file order."""
        reads = set(MODE_READS.get(mode, ()))
        if "est_roll" in self.rebuilt:
            reads.update(_ACCEL + _GYRO)
        return [c for c in runlog.COLUMN_NAMES if c in reads and c in self.logged]

    def columns_json(self, mode: str) -> dict[str, list[str]]:
        """``{"used": [...], "rebuilt": [...]}`` (the replay's ``--json`` ``columns``)."""
        return {"used": self.used(mode), "rebuilt": list(self.rebuilt)}

    def columns_note(self, mode: str) -> str:
        """One line: the columns used and those rebuilt (and from what)."""
        rebuilt = "; ".join(f"{k} from {v}" for k, v in self.rebuilt.items()) or "none"
        return f"columns: used {', '.join(self.used(mode))}; rebuilt {rebuilt}"


def gyro_body_rates(rows: np.ndarray, params: Params) -> np.ndarray:
    """(n, 2) body rates (x, y) [rad/s] of the raw gyro counts, before any offset."""
    counts = np.column_stack([rows["imu_gx"], rows["imu_gy"], rows["imu_gz"]]).astype(float)
    body = counts @ body_from_sensor(params.imu).T / params.imu.gyro_lsb_per_rad_s
    return body[:, :2]


def still_segment(rows: np.ndarray, params: Params) -> slice | None:
    """The first run of rows, at least :data:`STILL_S` long, with both encoders
    unchanged and the gyro counts within :data:`STILL_NOISE_SIGMAS` noise sigmas."""
    n_min = max(2, round(STILL_S / params.timing.control_dt))
    if len(rows) < n_min:
        return None
    moved = (np.diff(rows["enc_rw"].astype(np.int64)) != 0) | (
        np.diff(rows["enc_wheel"].astype(np.int64)) != 0)
    still = np.concatenate([[False], ~moved])  # row i still since row i - 1
    sigma = params.imu.gyro_noise_sigma * params.imu.gyro_lsb_per_rad_s + 0.5
    gyro = np.column_stack([rows[c] for c in _GYRO]).astype(float)
    start = None
    for i in range(len(rows) + 1):
        if i < len(rows) and still[i]:
            start = i - 1 if start is None else start
            continue
        if start is not None and i - start >= n_min:
            g = gyro[start:i]
            if np.all(np.abs(g - np.median(g, axis=0)) <= STILL_NOISE_SIGMAS * sigma):
                return slice(start, i)
        start = None
    return None


def _gyro_offset(rows: np.ndarray, params: Params, rates: np.ndarray,
                 logged: frozenset[str], calibration: Calibration | None
                 ) -> tuple[np.ndarray, str]:
    if calibration is not None:
        return np.asarray(calibration.gyro_offset, dtype=float), (
            f"the log's calibration ({calibration.source})")
    seg = still_segment(rows, params)
    if seg is not None:
        t = rows["t_us"]
        return rates[seg].mean(axis=0), (
            f"a still segment, {(t[seg.stop - 1] - t[seg.start]) * 1e-6:.2f} s from row "
            f"{seg.start}")
    dt = params.timing.control_dt
    if {"est_roll", "est_pitch"} <= logged and len(rows) >= 3:
        ang = np.column_stack([rows["est_roll"], rows["est_pitch"]]).astype(float)
        d = rates - np.gradient(ang, dt, axis=0)
        ok = np.all(np.isfinite(d), axis=1)
        if ok.any():
            return d[ok].mean(axis=0), ("estimated: mean gyro rate minus the logged "
                                        "angle's derivative (no calibration, no still "
                                        "segment)")
    return np.median(rates, axis=0), ("estimated: the log's median rate (no calibration, "
                                      "no still segment, no logged angle)")


def accel_tilt(rows: np.ndarray, params: Params) -> np.ndarray:
    """(n, 2) roll, pitch [rad] of the accelerometer counts (specific-force tilt)."""
    from twin.kinematics import tilt_from_specific_force

    counts = np.column_stack([rows[c] for c in _ACCEL]).astype(float)
    f = counts @ body_from_sensor(params.imu).T
    return np.array([tilt_from_specific_force(*v) for v in f.tolist()]).reshape(-1, 2)


def rebuild(rows: np.ndarray, params: Params, *, logged: Collection[str] | None = None,
            calibration: Calibration | None = None) -> Rebuilt:
    """Fill the missing ``est_*`` columns of ``rows`` (module docstring).

    ``params`` must already carry the log's sensor facts
    (:meth:`telemetry.replay.logs.ReplayLog.sensor_params`); ``logged`` the columns
    the log carries (default: :func:`logged_columns` of the values).
    """
    have = logged_columns(rows, logged)
    out = rows.copy()
    result = Rebuilt(out, have, calibration=calibration)
    est = {s: f"est_{s}" for s in runlog.STATE_NAMES}
    need = [c for c in est.values() if c not in have]
    if not need or not len(rows):
        return result
    dt = params.timing.control_dt
    gyro_ok = set(_GYRO) <= have
    offset = np.zeros(2)
    if gyro_ok:
        rates = gyro_body_rates(rows, params)
        offset, source = _gyro_offset(rows, params, rates, have, calibration)
        deg = np.degrees(offset)
        result.notes.append(f"gyro zero-rate offset x {deg[0]:+.3f}, y {deg[1]:+.3f} deg/s "
                            f"from {source}")
        for j, name in enumerate(("roll_rate", "pitch_rate")):
            if est[name] not in have:
                out[est[name]] = rates[:, j] - offset[j]
                result.rebuilt[est[name]] = f"{_GYRO[j]} (minus the zero-rate offset)"
        if calibration is None:
            level = np.zeros(2)
            if set(_ACCEL) <= have and {"est_roll", "est_pitch"} <= have:
                ang = np.column_stack([rows["est_roll"], rows["est_pitch"]]).astype(float)
                diff = accel_tilt(rows, params) - ang
                ok = np.all(np.isfinite(diff), axis=1)
                level = diff[ok].mean(axis=0) if ok.any() else level
            result.calibration = Calibration(level, offset, "estimated")
    if {"est_roll", "est_pitch"} - have and gyro_ok and set(_ACCEL) <= have:
        angles = _estimator_angles(rows, params, result.calibration)
        if calibration is None:
            result.notes.append("angles rebuilt without the robot's level calibration: "
                                "they carry its accelerometer's level offset")
        for j, name in enumerate(("roll", "pitch")):
            if est[name] not in have:
                out[est[name]] = angles[:, j]
                result.rebuilt[est[name]] = ("imu_ax, imu_ay, imu_az, imu_gx, imu_gy "
                                             "(the twin's Estimator)")
    enc = params.encoders
    for col, cpr, name in (("enc_rw", enc.rw_counts_per_rev, "rw_speed"),
                           ("enc_wheel", enc.wheel_counts_per_rev, "wheel_speed")):
        if est[name] in have or col not in have or len(rows) < 2:
            continue
        angle = rows[col].astype(np.int64).astype(float) * (2.0 * math.pi / cpr)
        speed = np.gradient(angle, dt)
        if name == "wheel_speed":
            speed = speed + out[est["pitch_rate"]]
        out[est[name]] = speed
        result.rebuilt[est[name]] = f"{col} differences ({cpr} counts/rev)"
    missing = [c for c in need if c not in result.rebuilt]
    if missing:
        result.notes.append("cannot rebuild " + ", ".join(missing) + " (no "
                            + _sources(missing, have) + " in the log)")
    return result


def _sources(missing: list[str], have: frozenset[str]) -> str:
    """The raw columns the missing ones would be rebuilt from and the log lacks."""
    needed: list[str] = []
    if any(c.endswith("_rate") for c in missing):
        needed += list(_GYRO)
    if "est_roll" in missing or "est_pitch" in missing:
        needed += [*_ACCEL, *_GYRO]
    if "est_rw_speed" in missing:
        needed.append("enc_rw")
    if "est_wheel_speed" in missing:
        needed.append("enc_wheel")
    return ", ".join(c for c in dict.fromkeys(needed) if c not in have)


def _estimator_angles(rows: np.ndarray, params: Params, calibration: Calibration | None
                      ) -> np.ndarray:
    """(n, 2) roll, pitch of the twin's estimator over the logged readings."""
    from twin.estimator import Estimator

    est = Estimator(params)
    if calibration is not None:
        calibration.apply(est)
    imu = np.column_stack([rows[f"imu_{a}"] for a in runlog.IMU_AXES])
    out = np.empty((len(rows), 2))
    for i in range(len(rows)):
        x = est.update(imu[i], int(rows["enc_rw"][i]), int(rows["enc_wheel"][i]))
        out[i] = x[1], x[4]
    return out
