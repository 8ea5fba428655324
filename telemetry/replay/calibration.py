"""The level calibration a log was made with: from its header, or from the twin.

The firmware (and :class:`twin.loop.ClosedLoop`) averages the IMU upright and at rest
before the run (``params.estimator.calibration_s``) and subtracts the result inside its
estimator: the accelerometer's (roll, pitch) as the level zero, the gyro's (x, y) as the
zero-rate offsets. Replaying the estimator needs the same offsets, and the raw gyro
counts compared in plant mode are corrected by them. A log carries them as header
parameters (:data:`telemetry.wire.CALIBRATION_KEYS`); a twin-made table does not, so
:func:`twin_calibration` recomputes the twin's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from telemetry.wire import CALIBRATION_KEYS, HeaderInfo
from twin.params import Params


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
