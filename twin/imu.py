"""MPU-6050 model (the GY-86 board's accelerometer and gyroscope).

The simulation hands this model the *true* body-frame angular velocity and the *true*
specific force at the mounting point; the model returns the raw int16 counts the
firmware would read. Helpers compute the specific force from the simulated motion, so
the accelerometer sees gravity plus the point's linear acceleration (tangential,
centripetal and travel terms), not gravity alone.

Error model per axis, in this order (MPU-6050 product specification, see
:mod:`twin.sensor_params`):

1. rotate body -> sensor frame (mounting orientation);
2. digital low-pass: a first-order lag whose time constant is the datasheet delay of the
   chosen DLPF_CFG (register 26);
3. scale error ``(1 + s)``, s drawn uniform in +-tolerance once per run;
4. bias: a constant drawn once per run plus a random walk;
5. white noise ``σ = density * sqrt(B)``, B the DLPF bandwidth of the setting (the band
   the density integrates over; samples at 100 Hz from the >= 1 kHz internal stream are
   uncorrelated);
6. scale to LSB, saturate at the int16 range of the selected full scale, round;
7. transport latency of whole read periods.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from twin import kinematics
from twin.kinematics import rot_x, rot_y, rot_z
from twin.sensor_params import Imu

INT16_MIN = -32768
INT16_MAX = 32767
DRAW_BLOCK = 128
"""Samples' worth of noise drawn per call of the generator (a speed setting only)."""


def point_acceleration(
    accel_origin: np.ndarray, alpha: np.ndarray, omega: np.ndarray, r: np.ndarray
) -> np.ndarray:
    """Acceleration [m/s²] of a point fixed on a rigid body, all vectors in one frame.

    ``a_P = a_O + α × r + ω × (ω × r)`` with ``a_O`` the acceleration of the body's
    reference point, α [rad/s²] and ω [rad/s] the body's angular acceleration and
    velocity, and r [m] the vector from the reference point to P.
    """
    return accel_origin + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))


def specific_force(
    accel_world_of_point: np.ndarray, R_world_from_body: np.ndarray, g: float
) -> np.ndarray:
    """Specific force [m/s²] in the body frame at a point with world acceleration a.

    ``f = Rᵀ (a - g_vec)`` with ``g_vec = (0, 0, -g)``: an accelerometer at rest reads
    +g along the world's up direction, and in free fall reads zero.
    """
    return R_world_from_body.T @ (accel_world_of_point - np.array([0.0, 0.0, -g]))


def body_from_sensor(params: Imu) -> np.ndarray:
    """Rotation from the sensor frame to the body frame, ``Rz Ry Rx`` of the mount angles."""
    return (
        rot_z(math.radians(params.mount_yaw_deg))
        @ rot_y(math.radians(params.mount_pitch_deg))
        @ rot_x(math.radians(params.mount_roll_deg))
    )


class Mpu6050:
    """A sampled MPU-6050 with its own random generator.

    Parameters
    ----------
    params
        The :class:`~twin.sensor_params.Imu` section.
    dt
        Read period [s] (the control period).
    rng
        Generator for this sensor only (spawned from the run's seed).
    g
        Gravity [m/s²] used for the accelerometer's g-based units.
    """

    def __init__(self, params: Imu, dt: float, rng: np.random.Generator, g: float) -> None:
        self.params = params
        self.dt = dt
        self.g = g
        self._rng = rng
        self._sensor_from_body = body_from_sensor(params).T
        self._sensor_rows = tuple(self._sensor_from_body.ravel().tolist())
        """The mounting rotation's 9 entries row by row, for :func:`twin.kinematics.rotate`."""
        self._mounted_level = self._sensor_rows == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        """Sensor axes = body axes (the default mounting): nothing to rotate."""
        lsb_a = params.accel_lsb_per_m_s2(g)
        lsb_g = params.gyro_lsb_per_rad_s
        self.lsb = np.array([lsb_a] * 3 + [lsb_g] * 3)
        """Counts per SI unit for (ax, ay, az [m/s²], gx, gy, gz [rad/s])."""
        lag = params.dlpf_lag
        taus = [params.accel_delay_s * lag] * 3 + [params.gyro_delay_s * lag] * 3
        keep = [math.exp(-dt / t) if t > 0 else 0.0 for t in taus]
        # Per-axis constants as tuples of floats: sample() runs on Python floats (six
        # values: several times faster than numpy's per-call cost, the same IEEE
        # arithmetic element by element).
        self._keep = tuple(keep)
        self._pass = tuple(1.0 - k for k in keep)
        """The low-pass's input weight per axis, ``1 - keep``."""
        self._sigma = (params.accel_noise_sigma(g),) * 3 + (params.gyro_noise_sigma,) * 3
        self._walk = tuple(math.sqrt(dt) * w for w in
                           [params.accel_bias_walk * 1e-3 * g] * 3
                           + [math.radians(params.gyro_bias_walk)] * 3)
        self._lsb = tuple(self.lsb.tolist())
        self.reset()

    def reset(self) -> None:
        """Draw this run's constant bias and scale errors; clear filter and latency."""
        p, g = self.params, self.g
        b0 = np.array([p.accel_bias_sigma * 1e-3 * g] * 3 + [math.radians(p.gyro_bias_sigma)] * 3)
        tol = np.array([p.accel_scale_tolerance] * 3 + [p.gyro_scale_tolerance] * 3)
        self.bias = (b0 * self._rng.standard_normal(6)).tolist()
        """Current bias per axis in SI units (sensor frame), true value for tests."""
        self.scale = (1.0 + tol * self._rng.uniform(-1.0, 1.0, 6)).tolist()
        self._lpf: list[float] | None = None
        self._line: deque[np.ndarray] = deque()
        self._draws: list[list[float]] = []

    def _next_draw(self) -> list[float]:
        """This sample's 12 standard normals: white noise (6), then bias walk (6).

        Drawn ``DRAW_BLOCK`` samples at a time: the generator fills an array in order,
        so the values are those of one ``standard_normal(12)`` per sample.
        """
        if not self._draws:
            self._draws = self._rng.standard_normal((DRAW_BLOCK, 12)).tolist()
            self._draws.reverse()  # pop() from the end takes them in order
        return self._draws.pop()

    def sample(self, omega_body: Sequence[float], f_body: Sequence[float]) -> np.ndarray:
        """One read: true ω [rad/s] and specific force [m/s²] (body frame) -> counts.

        Returns the six readings (ax, ay, az, gx, gy, gz) in LSB as float64 whole
        numbers (or exact floats when ``quantize`` is off), saturated to int16.
        """
        if self._mounted_level:
            x = (*f_body, *omega_body)
        else:
            rows = self._sensor_rows
            x = kinematics.rotate(rows, f_body) + kinematics.rotate(rows, omega_body)
        if self._lpf is None:
            lpf = list(x)
        else:
            lpf = [k * old + w * new
                   for k, old, w, new in zip(self._keep, self._lpf, self._pass, x, strict=True)]
        self._lpf = lpf
        draw = self._next_draw()
        y = [s * v + b + sigma * n for s, v, b, sigma, n in
             zip(self.scale, lpf, self.bias, self._sigma, draw[:6], strict=True)]
        self.bias = [b + w * n for b, w, n in zip(self.bias, self._walk, draw[6:], strict=True)]
        counts = [v * k for v, k in zip(y, self._lsb, strict=True)]
        # saturate to the int16 range; a NaN stays NaN, as with np.clip
        counts = [INT16_MIN if c < INT16_MIN else INT16_MAX if c > INT16_MAX else c
                  for c in counts]
        out = np.array(counts, dtype=float)
        if self.params.quantize:
            out = np.rint(out)
        if self.params.latency_samples == 0:
            return out
        self._line.append(out)
        if len(self._line) <= self.params.latency_samples:
            return self._line[0]
        return self._line.popleft()

    def to_si(self, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Counts -> (specific force [m/s²], ω [rad/s]) in the body frame.

        This is the firmware's conversion: nominal sensitivity and the known mounting;
        it does not know the bias or scale errors.
        """
        si = counts / self.lsb
        R = self._sensor_from_body.T
        return R @ si[:3], R @ si[3:]
