"""Plant mode's sensor comparison: the twin's readings against the logged raw readings.

In every plant-replay window the twin's motion is turned into what the robot's sensors
would have read, and compared with the logged raw readings at the same rows:

* **gyro** (x, y): the twin's body angular velocity, rotated into the sensor frame and
  multiplied by the IMU's nominal scale (``params.imu.gyro_lsb_per_rad_s``), against the
  logged ``imu_gx``, ``imu_gy`` counts minus the level calibration's zero-rate offsets
  (:mod:`telemetry.replay.calibration`; none known: the raw counts, and the offset shows
  up as bias). The IMU's low-pass, noise and scale error are *not* simulated here: they
  are part of what the comparison measures.
* **encoders** (reaction wheel, travel wheel): the twin's joint-angle change over each
  control period in counts (``cpr / 2π``), against the logged count increments. Gearbox
  backlash (the encoder is on the motor side) and quantization show up as error.

Rows 1..H of each window are scored (row 0 is the restart). Per channel
``sensors.<channel>.{rmse,max,bias,fit_pct}`` in counts (per control period for the
encoders); ``fit_pct = 100 (1 - ‖e‖ / ‖y - mean y‖)`` of the logged signal y. They are
reported, not gated, by default (docs/replay.md gives the spread over nominal logs).
"""

from __future__ import annotations

import math

import numpy as np

from telemetry.replay.calibration import Calibration
from telemetry.replay.metrics import Metric, Thresholds, error_stats
from telemetry.replay.plant import PlantPrediction
from twin.imu import body_from_sensor
from twin.params import Params

CHANNELS: tuple[str, ...] = ("gyro_x", "gyro_y", "enc_rw", "enc_wheel")
UNITS = {"gyro_x": "count", "gyro_y": "count", "enc_rw": "count/period",
         "enc_wheel": "count/period"}


def logged_readings(rows: np.ndarray, params: Params,
                    calibration: Calibration | None) -> np.ndarray:
    """(n, 4): calibrated gyro x, y counts; encoder increments since the previous row
    (NaN on the first row)."""
    n = len(rows)
    out = np.full((n, 4), np.nan)
    gyro = np.column_stack([rows["imu_gx"], rows["imu_gy"], rows["imu_gz"]]).astype(float)
    if calibration is not None:
        off_body = np.array([*np.asarray(calibration.gyro_offset, dtype=float), 0.0])
        sensor_from_body = body_from_sensor(params.imu).T
        gyro = gyro - params.imu.gyro_lsb_per_rad_s * (sensor_from_body @ off_body)
    out[:, :2] = gyro[:, :2]
    for j, col in enumerate(("enc_rw", "enc_wheel")):
        c = rows[col].astype(np.int64)
        out[1:, 2 + j] = np.diff(c).astype(float)
    return out


def twin_readings(pred: PlantPrediction, params: Params) -> np.ndarray:
    """(W, H + 1, 4): the twin's gyro x, y counts and encoder increments (NaN at k = 0)."""
    w, h1 = pred.predicted.shape[:2]
    out = np.full((w, h1, 4), np.nan)
    if pred.omega_body is None or pred.joint_angles is None:
        return out
    sensor_from_body = body_from_sensor(params.imu).T
    rates = pred.omega_body @ sensor_from_body.T * params.imu.gyro_lsb_per_rad_s
    out[:, :, :2] = rates[:, :, :2]
    enc = params.encoders
    per_rad = np.array([enc.rw_counts_per_rev, enc.wheel_counts_per_rev]) / (2.0 * math.pi)
    out[:, 1:, 2:] = np.diff(pred.joint_angles, axis=1) * per_rad
    return out


def window_pairs(pred: PlantPrediction, logged: np.ndarray, twin: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(twin, logged) readings at rows 1..H of every window, (W * H, 4) each."""
    h1 = pred.predicted.shape[1]
    if not len(pred.starts):
        return np.zeros((0, 4)), np.zeros((0, 4))
    idx = pred.starts[:, None] + np.arange(1, h1)[None, :]
    ok = idx < len(logged)
    return twin[:, 1:][ok], logged[np.where(ok, idx, 0)][ok]


def sensor_metrics(rows: np.ndarray, pred: PlantPrediction, params: Params,
                   thresholds: Thresholds, calibration: Calibration | None
                   ) -> tuple[list[Metric], np.ndarray, np.ndarray]:
    """Metrics (module docstring), and the logged (n, 4) and twin (W, H + 1, 4) readings."""
    logged = logged_readings(rows, params, calibration)
    twin = twin_readings(pred, params)
    a, b = window_pairs(pred, logged, twin)
    out: list[Metric] = []
    for j, ch in enumerate(CHANNELS):
        st = error_stats(a[:, j] - b[:, j], b[:, j]) if len(a) else error_stats(
            np.zeros(0), np.zeros(0))
        for stat, value in st.items():
            unit = "%" if stat == "fit_pct" else UNITS[ch]
            out.append(thresholds.metric(f"sensors.{ch}.{stat}", value, unit))
    return out, logged, twin
