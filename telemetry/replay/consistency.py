"""Do the log's signals agree with each other? Catch a wrong resolution, sign or scale.

Before the twin is compared with a log, the log's own signals are compared with each
other, each pair by the scale ratio ``k`` that least squares fits between them
(``k = a·b / a·a`` on mean-removed signals; 1 when they agree):

* **gyro vs angle** (``gyro_x/roll``, ``gyro_y/pitch``): the logged angle estimate's
  change over :data:`SPAN_S` against the gyro's body rate integrated over the same
  interval (trapezoid). The estimate integrates the gyro, so they agree to the gyro's
  scale tolerance (±3 %, MPU-6050 product specification 6.1) and the accelerometer
  corrections. Integrated, not differentiated: the body's pitch rate carries vibration
  far above what 100 Hz angle differences resolve (on a twin log, d(true pitch)/dt
  against the gyro gives 0.54, the 0.1 s increments 0.96). Only when the angle was
  logged (an angle rebuilt from the gyro would agree by construction).
* **encoder vs roll dynamics** (``enc_rw/motor``): the reaction wheel obeys the motor
  law of eq. 15 with the eq. 1 low-pass, ``J_r (θ̈r + φ̈) = G u_f − D θ̇r``
  (``G = K_t V / R``, ``D = K_t K_e / R + B_v``; :mod:`telemetry.replay.align`),
  integrated over :data:`SPAN_S`. With the encoder angle ``θ`` and speed ``v`` at the
  assumed resolution and ``θ̇r = k v``: ``k (J_r Δv + D Δθ) = G ∫u_f dt − J_r Δφ̇``.
  Integrated because the encoder's quantization makes its second difference noisy, and
  noise in the regressor shrinks ``k`` (on the firmware-style logs with pushes and a
  1000-count encoder, the per-sample form gave 0.77–0.82, the 0.1 s form 0.96). No other
  measurement fixes the encoder's scale, so this uses the nominal model; a robot that
  differs from it moves ``k`` (below).
* **accelerometer sign**: upright, ``imu_az`` reads +1 g; the accelerometer tilt
  against the logged angle has a positive slope.

Bound :data:`RATIO_BOUND`: a ratio off 1 by more than that factor either way (outside
0.8–1.25) warns; a factor, because a wrong resolution or scale is one (1000 counts
assumed for a 1320-count encoder gives 0.76, the reverse 1.31). The mistakes this is for are
large: a sign (k ≈ −1), the next gyro full scale (k = 2 or 1/2), an encoder counted
×1/×2/×4 or through another gearbox (1320 assumed for a 1000-count encoder: k = 1.31
measured). What a correct log gives stays well inside it (each ratio is printed in the
replay's ``consistency:`` line): the firmware CSV of ``tests/telemetry/
test_replay_firmware.py`` gyro/angle 1.09 and 1.06, encoder 0.995; the shipped example
journal (``telemetry replay examples/logs/perturbed-rw-inertia.journal --mode plant``,
a 15 % heavier wheel with backlash and a 2 °/s gyro bias spread) 1.11, 1.07 and 1.00. The
gyro ratios exceed 1 by the estimate's accelerometer corrections and the ±3 % gyro scale
tolerance. The encoder ratio follows the motor's damping, which dominates the fit: a
20 % heavier wheel with 60 % more friction (``D`` up 9.5 %, the largest changed robot the
threshold calibration must detect) raises it by that factor, to about 1.09 (same test
file). An encoder resolution wrong by less than about 20 % is therefore not caught
here. A warning names the likely cause: ``k < 0``: the sign; otherwise the resolution
or scale, with the value that makes ``k = 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from telemetry.replay.align import twin_applied_duty
from telemetry.replay.rebuild import Rebuilt, accel_tilt, gyro_body_rates
from twin.params import Params

RATIO_BOUND = 1.25
"""Largest accepted factor between a fitted scale ratio and 1, either way: ``k`` in
[1 / 1.25, 1.25] agrees (module docstring)."""
SPAN_S = 0.1
"""Interval over which each pair is compared as changes and integrals [s]."""
MIN_ROWS = 50
"""Fewest rows a ratio is fitted on (0.5 s at 100 Hz)."""


@dataclass
class Consistency:
    """Fitted scale ratios by pair name, and one warning per disagreement."""

    ratios: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def note(self) -> str:
        """One line with every ratio and the bound."""
        if not self.ratios:
            return "consistency: no pair of signals to check"
        body = ", ".join(f"{k} {v:+.3f}" for k, v in self.ratios.items())
        return (f"consistency: scale ratios {body} (1 = agree; warn outside "
                f"{1 / RATIO_BOUND:g}-{RATIO_BOUND:g})")


def scale_ratio(a: np.ndarray, b: np.ndarray) -> float:
    """Least-squares ``k`` in ``b ≈ k a`` on mean-removed finite samples (NaN if none)."""
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < MIN_ROWS:
        return math.nan
    x, y = a[ok] - a[ok].mean(), b[ok] - b[ok].mean()
    den = float(x @ x)
    return float(x @ y) / den if den > 0 else math.nan


def _agrees(k: float) -> bool:
    return not math.isfinite(k) or 1.0 / RATIO_BOUND <= k <= RATIO_BOUND


def check(rows: np.ndarray, params: Params, rebuilt: Rebuilt) -> Consistency:
    """Every pair of signals the log has (module docstring)."""
    out = Consistency()
    have = rebuilt.logged
    if len(rows) < MIN_ROWS:
        return out
    if {"imu_gx", "imu_gy"} <= have:
        for axis, angle in (("x", "roll"), ("y", "pitch")):
            if f"est_{angle}" not in have:
                continue
            k = gyro_angle_ratio(rows, params, angle)
            out.ratios[f"gyro_{axis}/{angle}"] = k
            if not _agrees(k):
                out.warnings.append(_gyro_cause(axis, angle, k, params))
    if {"enc_rw", "duty_rw"} <= have and np.isfinite(rows["est_roll_rate"]).all():
        k = _encoder_ratio(rows, params)
        out.ratios["enc_rw/motor"] = k
        if not _agrees(k):
            out.warnings.append(_encoder_cause(k, params))
    accel = ("imu_ax", "imu_ay", "imu_az")
    if set(accel) <= have:
        if np.mean(rows["imu_az"]) < 0:
            out.warnings.append("imu_az reads -1 g on average, an upright robot +1 g: "
                                "likely sign (sign = -1 on the accelerometer z column)")
        tilt = accel_tilt(rows, params)
        for j, (axis, angle) in enumerate((("y", "roll"), ("x", "pitch"))):
            if f"est_{angle}" not in have:
                continue
            k = scale_ratio(rows[f"est_{angle}"].astype(float), tilt[:, j])
            if math.isfinite(k) and k < 0:
                out.warnings.append(
                    f"the accelerometer's {angle} moves against est_{angle} (ratio "
                    f"{k:+.2f}): likely sign of imu_a{axis} (sign = -1 in the column map)")
    return out


def gyro_angle_ratio(rows: np.ndarray, params: Params, angle: str) -> float:
    """``k`` of ``est_{angle}`` (``"roll"`` or ``"pitch"``) against the gyro's body rate
    (``imu_gx``/``imu_gy``, with ``imu_gz`` for the mounting), each as its change over
    :data:`SPAN_S` (module docstring); NaN with too few rows."""
    dt = params.timing.control_dt
    span = max(1, round(SPAN_S / dt))
    j = ("roll", "pitch").index(angle)
    gyro = gyro_body_rates(rows, params)[:, j]
    turned = np.concatenate([[0.0], np.cumsum(0.5 * (gyro[1:] + gyro[:-1]) * dt)])
    a = rows[f"est_{angle}"].astype(float)
    return scale_ratio(turned[span:] - turned[:-span], a[span:] - a[:-span])


def _encoder_ratio(rows: np.ndarray, params: Params) -> float:
    """``k`` of the motor law integrated over :data:`SPAN_S` (module docstring)."""
    dt = params.timing.control_dt
    span = max(1, round(SPAN_S / dt))
    m = params.motor_rw
    jr = params.robot.rw_inertia
    gain = m.torque_constant * m.supply_voltage / m.resistance
    cpr = params.encoders.rw_counts_per_rev
    angle = rows["enc_rw"].astype(np.int64).astype(float) * (2 * math.pi / cpr)
    speed = np.gradient(angle, dt)
    duty = rows["duty_rw"].astype(float)
    if not np.isfinite(duty).all():
        return math.nan
    n_sub = params.timing.substeps
    u_f = twin_applied_duty(duty, params).reshape(len(rows), n_sub).mean(axis=1)
    drive = np.concatenate([[0.0], np.cumsum(0.5 * (u_f[1:] + u_f[:-1]) * dt)])  # ∫u_f dt
    roll_rate = rows["est_roll_rate"].astype(float)

    def change(x: np.ndarray) -> np.ndarray:
        return x[span:] - x[:-span]

    a = jr * change(speed) + m.damping * change(angle)
    b = gain * change(drive) - jr * change(roll_rate)
    return scale_ratio(a, b)


def _gyro_cause(axis: str, angle: str, k: float, params: Params) -> str:
    head = (f"gyro {axis} and est_{angle} disagree: the angle turns {k:+.2f} times the "
            f"integrated gyro rate (agree: {1 / RATIO_BOUND:g}-{RATIO_BOUND:g})")
    if k < 0:
        return f"{head}: likely sign (imu_g{axis} mounted flipped: sign = -1 in the column map)"
    from twin.sensor_params import GYRO_RANGES_DPS

    fits = params.imu.gyro_range_dps * k
    near = min(GYRO_RANGES_DPS, key=lambda r: abs(math.log(r / fits)))
    return (f"{head}: likely scale (imu.gyro_range_dps {params.imu.gyro_range_dps} "
            f"assumed; {near} fits, in the column map's [sensors])")


def _encoder_cause(k: float, params: Params) -> str:
    cpr = params.encoders.rw_counts_per_rev
    head = (f"enc_rw speed and the reaction wheel's motor law disagree: ratio {k:+.2f} "
            f"(agree: {1 / RATIO_BOUND:g}-{RATIO_BOUND:g})")
    if k < 0:
        return f"{head}: likely sign (enc_rw counts the other way: sign = -1 in the column map)"
    return (f"{head}: likely resolution (encoders.rw_counts_per_rev = {cpr} assumed; "
            f"about {cpr / k:.0f} fits, in the column map's [sensors])")
