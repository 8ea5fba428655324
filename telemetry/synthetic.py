"""Deterministic synthetic run-log rows: test and benchmark data without the physics.

A lightly damped roll and pitch oscillation with sensor-like noise, in the run-log schema.
It is *data* for exercising the wire format and the decoder (every column the wire carries
has a varying, known value), not a model of the robot; use ``twin.loop.stream`` for that.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from twin import runlog

ACC_LSB_PER_G = 16384.0
"""MPU-6050 style accelerometer scale at +-2 g [counts/g]."""
GYRO_LSB_PER_DPS = 131.0
"""MPU-6050 style gyro scale at +-250 deg/s [counts/(deg/s)]."""
ENC_CPR = 1440.0
"""Encoder counts per gearbox output revolution (assumption for the synthetic data)."""


def table(n: int, seed: int = 0, dt_us: int = 10000, t0_us: int = 0) -> np.ndarray:
    """``n`` rows at a period of ``dt_us`` [us], reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    rows = runlog.empty(n)
    k = np.arange(n)
    t = k * dt_us * 1e-6
    rows["t_us"] = t0_us + k * dt_us
    rows["seq"] = k
    roll = np.deg2rad(-5.0) * np.exp(-0.05 * t) * np.cos(2.1 * t)
    pitch = np.deg2rad(5.0) * np.exp(-0.05 * t) * np.cos(1.3 * t + 0.4)
    roll_rate = np.gradient(roll, t) if n > 1 else np.zeros(n)
    pitch_rate = np.gradient(pitch, t) if n > 1 else np.zeros(n)
    rw_speed = 20.0 * np.sin(0.7 * t)
    wheel_speed = 3.0 * np.sin(0.3 * t)
    truth = {"rw_speed": rw_speed, "roll": roll, "roll_rate": roll_rate,
             "wheel_speed": wheel_speed, "pitch": pitch, "pitch_rate": pitch_rate}
    for s in runlog.STATE_NAMES:
        rows[f"true_{s}"] = truth[s]
        rows[f"est_{s}"] = truth[s] + rng.normal(0.0, 0.002, n)
    g = 9.8
    acc = np.column_stack([g * np.sin(pitch), -g * np.sin(roll), g * np.cos(roll) * np.cos(pitch)])
    gyro = np.column_stack([roll_rate, pitch_rate, 0.05 * np.sin(0.2 * t)])
    counts = np.column_stack([acc / g * ACC_LSB_PER_G, np.rad2deg(gyro) * GYRO_LSB_PER_DPS])
    counts += rng.normal(0.0, 20.0, counts.shape)
    for i, a in enumerate(runlog.IMU_AXES):
        rows[f"imu_{a}"] = np.clip(np.rint(counts[:, i]), -32768, 32767)
    dt = dt_us * 1e-6
    rows["enc_rw"] = np.rint(np.cumsum(rw_speed) * dt * ENC_CPR / (2 * np.pi))
    rows["enc_wheel"] = np.rint(np.cumsum(wheel_speed) * dt * ENC_CPR / (2 * np.pi))
    rows["duty_rw"] = np.clip(-3.0 * roll - 0.2 * roll_rate, -1, 1)
    rows["duty_wheel"] = np.clip(-2.0 * pitch - 0.1 * pitch_rate, -1, 1)
    rows["battery_v"] = 12.0 - 0.0001 * t + rng.normal(0.0, 0.01, n)
    rows["loop_overruns"] = np.cumsum(rng.random(n) < 0.001)
    return rows


def stream(seconds: float, seed: int = 0, dt_us: int = 10000) -> Iterator[np.void]:
    """Rows of :func:`table` one at a time, like ``twin.loop.stream`` yields them."""
    yield from table(round(seconds * 1e6 / dt_us), seed, dt_us)


def frames(n: int, seed: int = 0) -> tuple[np.ndarray, list[bytes]]:
    """``n`` rows of :func:`table` and one encoded sample frame per row (seq = row index)."""
    from telemetry import wire

    rows = table(n, seed)
    return rows, wire.encode_samples(rows, np.arange(n))
