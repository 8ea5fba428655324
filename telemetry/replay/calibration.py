"""The level calibration a log was made with: from its header, or from the twin.

The firmware (and :class:`twin.loop.ClosedLoop`) averages the IMU upright and at rest
before the run (``params.estimator.calibration_s``) and subtracts the result inside its
estimator: the accelerometer's (roll, pitch) as the level zero, the gyro's (x, y) as the
zero-rate offsets. Replaying the estimator needs the same offsets, and the raw gyro
counts compared in plant mode are corrected by them. A log carries them as header
parameters (:data:`telemetry.wire.CALIBRATION_KEYS`); a text log gives them through its
column map's ``[calibration]`` (literal values, or read from the boot banner the firmware
prints, :class:`telemetry.csvlog.CalibrationSpec`), converted by :func:`from_text`; a
twin-made table carries none, so :func:`twin_calibration` recomputes the twin's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from telemetry.csvlog import UNITS, CalibrationSpec
from telemetry.wire import CALIBRATION_KEYS, HeaderInfo
from twin.imu import body_from_sensor
from twin.params import Params

_COUNTS = ("count", "counts")


@dataclass(frozen=True)
class Calibration:
    """Level calibration: accelerometer level (roll, pitch) [rad], gyro zero rate (x, y)
    [rad/s], and where it came from (``"header"``, ``"twin"``, ``"given"``)."""

    level_offset: np.ndarray
    gyro_offset: np.ndarray
    source: str = "given"

    def to_json(self) -> dict[str, Any]:
        return {"level_offset_rad": [float(v) for v in self.level_offset],
                "gyro_offset_rad_s": [float(v) for v in self.gyro_offset],
                "source": self.source}

    def apply(self, estimator: Any) -> None:
        """Give a :class:`twin.estimator.Estimator` these offsets."""
        estimator.set_calibration(self.level_offset, self.gyro_offset)


def from_header(header: HeaderInfo | None) -> Calibration | None:
    """The calibration in a header's parameters, or None when it has none (or a part).

    Raises
    ------
    ValueError
        A calibration value in the header is NaN or infinite (a firmware that sent one
        did not calibrate; replaying with it would compare nothing).
    """
    if header is None or not all(k in header.params for k in CALIBRATION_KEYS):
        return None
    v = [float(header.params[k]) for k in CALIBRATION_KEYS]
    bad = [f"{k} = {x!r}" for k, x in zip(CALIBRATION_KEYS, v, strict=True)
           if not math.isfinite(x)]
    if bad:
        raise ValueError(f"the header's level calibration is non-finite: {', '.join(bad)}")
    return Calibration(np.array(v[:2]), np.array(v[2:]), "header")


def from_text(spec: CalibrationSpec, printed: dict[str, float], params: Params,
              source: str = "column map") -> Calibration:
    """The calibration a column map's ``[calibration]`` gives, in the estimator's units.

    ``printed``: the four values as printed (:attr:`telemetry.csvlog.CsvStats.calibration`).
    Level angles: ``printed * sign`` in their unit, to rad. Gyro offsets given as rates
    are body-frame rates, to rad/s; given in counts, they are the printed sensor axes'
    counts: times ``sign``, over ``imu.gyro_lsb_per_rad_s`` and rotated by the IMU
    mounting into the body frame with the z offset taken as 0 (exact for the default
    mounting, whose sensor axes are the body's).
    """
    def value(name: str) -> float:
        return printed[name] * spec.keys[name].sign

    level = np.array([value(k) * UNITS["rad"][spec.keys[k].unit]
                      for k in ("cal_roll", "cal_pitch")])
    gyro_keys = ("cal_gyro_x", "cal_gyro_y")
    if all(spec.keys[k].unit in _COUNTS for k in gyro_keys):
        counts = np.array([value("cal_gyro_x"), value("cal_gyro_y"), 0.0])
        gyro = (body_from_sensor(params.imu) @ counts / params.imu.gyro_lsb_per_rad_s)[:2]
    else:
        gyro = np.array([value(k) / params.imu.gyro_lsb_per_rad_s
                         if spec.keys[k].unit in _COUNTS
                         else value(k) * UNITS["rad/s"][spec.keys[k].unit]
                         for k in gyro_keys])
    return Calibration(level, gyro, source)


def from_estimator(estimator: Any) -> Calibration:
    """The calibration a twin estimator holds (exact copies of its offsets)."""
    level, gyro = estimator.calibration()
    return Calibration(level, gyro, "twin")


def twin_calibration(params: Params, seed: int = 0, sensors: str = "gy86") -> Calibration:
    """The calibration :class:`twin.loop.ClosedLoop` makes for this run seed.

    The calibration readings come from the run's own sensor stream before the run, so
    they depend on the parameters, the seed and the sensor mode only (not on the
    scenario or the controller); a loop is built (and closed) to make them.
    """
    from twin.loop import ClosedLoop

    loop = ClosedLoop(params, sensors=sensors, seed=seed)
    try:
        if loop.estimator is None:
            return Calibration(np.zeros(2), np.zeros(2), "twin")
        return from_estimator(loop.estimator)
    finally:
        loop.close()
