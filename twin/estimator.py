"""The onboard estimator: the paper's Kalman filter on the IMU plus encoder speeds.

Neves & Angélico (Sec. II): "A Kalman filter is used to estimate the angular positions by
fusing the gyroscope and accelerometer data, and their angular speeds are obtained
directly from the gyroscope"; wheel speeds come from the encoders. Per tilt axis the
filter is the classic two-state form with the gyro as input::

    x = [angle, gyro bias]ᵀ,   u = measured rate,   z = accelerometer angle

    x_k = F x_{k-1} + B u_k,   F = [[1, -Ts], [0, 1]],   B = [Ts, 0]ᵀ,   H = [1, 0]

with ``u_k = (ω_k + ω_{k-1}) / 2``: the trapezoid over the period. The paper does not
state its discretization; the one-sided rectangle ``u_k = ω_k`` lags the angle by half a
sample (``Ts ω / 2``), which the bias state then absorbs as a fake, slowly varying bias
and which made the filter measurably overconfident in the NEES test
(``tests/test_estimator.py``) under motion.

Covariances follow from :class:`twin.sensor_params.Imu` (nothing hand-tuned):

* ``Q[0,0] = Ts² (σ_g² + q_g²/12)``: gyro white noise per sample (density times
  sqrt(DLPF bandwidth)) plus its quantization, integrated over one period;
* ``Q[1,1] = w_g² Ts``: the gyro bias random walk;
* ``R = (σ_a² + q_a²/12) / g²``: accelerometer noise and quantization mapped to angle
  (small-angle slope of atan2 is 1/g);
* ``P_0 = diag(R, σ_b0²)``: the first accelerometer angle, and the residual bias spread.

Unmodelled on purpose (as on the robot): scale errors, the accelerometer bias, and the
sensor's linear acceleration, which all show up as estimation error against the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.encoders import SpeedEstimator
from twin.imu import body_from_sensor
from twin.kalman import KalmanFilter
from twin.kalman_schedule import SCHEDULES, GainSchedules
from twin.kinematics import tilt_from_specific_force
from twin.params import Params


@dataclass(frozen=True)
class AxisNoise:
    """Covariances of one tilt axis's filter, in rad and rad/s."""

    q_angle: float
    q_bias: float
    r_angle: float
    p0_bias: float


def axis_noise(params: Params) -> AxisNoise:
    """The filter covariances derived from the IMU parameters (module docstring)."""
    imu, ts, g = params.imu, params.timing.control_dt, params.robot.gravity
    q_gyro = 1.0 / imu.gyro_lsb_per_rad_s
    q_acc = 1.0 / imu.accel_lsb_per_m_s2(g)
    quant = 1.0 if imu.quantize else 0.0
    var_rate = imu.gyro_noise_sigma**2 + quant * q_gyro**2 / 12.0
    var_acc = imu.accel_noise_sigma(g) ** 2 + quant * q_acc**2 / 12.0
    # Ideal sensors give zero variances; a floor far below any real sensor keeps the
    # innovation covariance invertible (it is not a tuning knob).
    floor = 1e-14
    return AxisNoise(
        q_angle=max(ts * ts * var_rate, floor),
        q_bias=max(math.radians(imu.gyro_bias_walk) ** 2 * ts, floor),
        r_angle=max(var_acc / (g * g), floor),
        p0_bias=max(math.radians(imu.gyro_bias_sigma) ** 2, floor),
    )


def inverse_diagonal(s: np.ndarray) -> np.ndarray:
    """Inverse of the (2, 2) innovation covariance of :class:`TiltFilters`.

    The two axes' measurements are independent, so ``S = H P Hᵀ + R`` is diagonal
    (its off-diagonal entries are sums of products with P's structural zeros, so
    exactly ±0) and its inverse is the elementwise reciprocal of the diagonal, in
    the array's precision. That is bit-identical to the ``np.linalg.inv`` of each
    axis's 1×1 ``S`` (LAPACK's LU solve of ``s x = 1`` is the single division
    ``1 / s``). ``S`` never has a zero on the diagonal here: R has a positive floor
    (:func:`axis_noise`).
    """
    return np.reciprocal(s, out=np.zeros(s.shape, s.dtype), where=_DIAGONAL)


_DIAGONAL = np.eye(2, dtype=bool)
"""Where :func:`inverse_diagonal` inverts (a constant mask)."""


class TiltFilters:
    """Both axes' [angle, bias] Kalman filters as one :class:`twin.kalman.KalmanFilter`.

    State ``[roll, roll bias, pitch, pitch bias]`` [rad, rad/s], input the two
    measured rates [rad/s], measurement the two accelerometer angles [rad]. F, B, H,
    Q, R and the initial P are block diagonal with one identical 2-state block per
    axis (module docstring), so the axes never couple and every entry equals what a
    separate 2-state filter per axis computes: the cross-axis terms of each product
    are exact zeros (checked bit for bit against two filterpy filters, float64 and
    float32, by ``tests/test_estimator.py``). One filter instead of two halves the
    per-step overhead, which is most of the estimator's cost.

    ``dtype`` float32 mirrors single-precision firmware. The inverse of the innovation
    covariance is :func:`inverse_diagonal`.

    Parameters
    ----------
    noise, ts, dtype
        The filter model: covariances, control period [s], precision.
    schedules
        Where the gain and covariance of each step are kept for later filters of the
        same model (:mod:`twin.kalman_schedule`); None computes every step in full.
    """

    def __init__(self, noise: AxisNoise, ts: float, dtype: type = np.float64,
                 schedules: GainSchedules | None = SCHEDULES) -> None:
        self.dtype = np.dtype(dtype)
        self.noise = noise
        f, b = np.array([[1.0, -ts], [0.0, 1.0]]), np.array([[ts], [0.0]])
        zero_f, zero_b = np.zeros((2, 2)), np.zeros((2, 1))
        self._kf = KalmanFilter(
            F=np.block([[f, zero_f], [zero_f, f]]),
            B=np.block([[b, zero_b], [zero_b, b]]),
            H=np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]),
            Q=np.diag([noise.q_angle, noise.q_bias] * 2),
            R=np.diag([noise.r_angle] * 2),
            x0=np.zeros((4, 1)), P0=self._initial_covariance(),
            dtype=self.dtype, inverse=inverse_diagonal)
        self._schedule = (schedules.schedule((noise, float(ts), self.dtype))
                          if schedules is not None else None)
        # float64 arithmetic on Python floats is numpy's float64 arithmetic, cheaper
        self.scalar = float if self.dtype == np.float64 else self.dtype.type
        """The scalar type of the filter's arithmetic (Python float for float64)."""
        self._u = np.zeros((2, 1), dtype=dtype)
        self._z = np.zeros((2, 1), dtype=dtype)
        self.reset()

    def _initial_covariance(self) -> np.ndarray:
        """P₀ = diag(R, σ_b0²) per axis (module docstring)."""
        return np.diag([self.noise.r_angle, self.noise.p0_bias] * 2).astype(self.dtype)

    def reset(self) -> None:
        """Back to the uninitialized state (the next update seeds the angles)."""
        self.initialized = False
        self.updates = 0
        """Predict-update steps since the filter was seeded with its first angles."""
        self._last_rates = (0.0, 0.0)
        self._kf.x = np.zeros((4, 1), dtype=self.dtype)
        self._kf.P = self._initial_covariance()

    def step(self, roll_rate: float, pitch_rate: float, roll_meas: float,
             pitch_meas: float) -> list[float]:
        """Predict with the measured rates [rad/s], update with the accelerometer
        angles [rad].

        Returns [roll, roll bias, pitch, pitch bias] [rad, rad/s] after the update.
        """
        kf, cast = self._kf, self.scalar
        if not self.initialized:
            kf.x = np.array([[roll_meas], [0.0], [pitch_meas], [0.0]], dtype=self.dtype)
            self.initialized = True
        else:
            # u = (ω_k + ω_{k-1}) / 2: the trapezoid over the period
            last_roll, last_pitch = self._last_rates
            self._u[0, 0] = 0.5 * (cast(roll_rate) + cast(last_roll))
            self._u[1, 0] = 0.5 * (cast(pitch_rate) + cast(last_pitch))
            self._z[0, 0] = roll_meas
            self._z[1, 0] = pitch_meas
            known = self._schedule.lookup(self.updates) if self._schedule else None
            if known is None:
                kf.predict(self._u)
                kf.update(self._z)
                if self._schedule is not None:
                    self._schedule.record(self.updates, kf.K, kf.P)
            else:
                kf.step_with_gain(self._u, self._z, *known)
            self.updates += 1
        self._last_rates = (roll_rate, pitch_rate)
        return kf.x[:, 0].tolist()

    def seed(self, x: tuple[float, float, float, float], last_rates: tuple[float, float],
             updates: int) -> None:
        """Put the filter where ``updates`` updates would have left it with state ``x``.

        P after n updates does not depend on the data (the Riccati recursion), so it is
        reproduced by running n updates on zeros; the state is then set to ``x``
        ([roll, roll bias, pitch, pitch bias]) and ``last_rates`` (roll, pitch)
        [rad/s] become the previous gyro rates of the trapezoid. Used to resume a
        filter from a logged estimate.
        """
        self.reset()
        for _ in range(max(1, updates)):
            self.step(0.0, 0.0, 0.0, 0.0)
        self._kf.x = np.array(x, dtype=self.dtype).reshape(4, 1)
        self._last_rates = last_rates

    @property
    def x(self) -> np.ndarray:
        """State [roll, roll bias, pitch, pitch bias], (4,)."""
        return self._kf.x[:, 0].copy()

    @property
    def P(self) -> np.ndarray:
        """State covariance, (4, 4), block diagonal."""
        return self._kf.P.copy()

    def axis(self, i: int) -> AxisFilter:
        """One axis's view (0: roll, 1: pitch)."""
        return AxisFilter(self, i)


@dataclass(frozen=True)
class AxisFilter:
    """Read-only view of one axis (0: roll, 1: pitch) of a :class:`TiltFilters`."""

    filters: TiltFilters
    index: int

    @property
    def x(self) -> np.ndarray:
        """State [angle, bias], (2,)."""
        i = 2 * self.index
        return self.filters.x[i:i + 2]

    @property
    def P(self) -> np.ndarray:
        """State covariance, (2, 2)."""
        i = 2 * self.index
        return self.filters.P[i:i + 2, i:i + 2].copy()


class Estimator:
    """Raw IMU counts and encoder counts -> the paper's 6-state estimate.

    Output order is ``twin.runlog.STATE_NAMES``:
    [rw_speed, roll, roll_rate, wheel_speed, pitch, pitch_rate]. The travel wheel's
    encoder counts the joint (wheel relative to body); the ground speed adds the pitch
    rate, ``θ̇w = θ̇_joint + ψ̇``.

    ``schedules`` keeps the Kalman gains between estimators of the same IMU model
    (:mod:`twin.kalman_schedule`; None: every step in full); the estimates are the same
    bits either way.
    """

    def __init__(self, params: Params, schedules: GainSchedules | None = SCHEDULES) -> None:
        self.params = params
        ts = params.timing.control_dt
        dtype = np.float32 if params.estimator.float32 else np.float64
        self.dtype = np.dtype(dtype)
        noise = axis_noise(params)
        self.tilt = TiltFilters(noise, ts, dtype, schedules)
        self.roll_filter = self.tilt.axis(0)
        self.pitch_filter = self.tilt.axis(1)
        imu, g = params.imu, params.robot.gravity
        # counts -> body-frame SI in one product: the mounting rotation with each
        # column scaled by its LSB size, once per sensor (accelerometer, gyro)
        rotation, zero = body_from_sensor(imu), np.zeros((3, 3))
        lsb_accel = np.array(imu.accel_lsb_per_m_s2(g), dtype=dtype)
        lsb_gyro = np.array(imu.gyro_lsb_per_rad_s, dtype=dtype)
        self._body_si_per_count = np.block(
            [[rotation / lsb_accel, zero], [zero, rotation / lsb_gyro]]).astype(dtype)
        self._set_offsets(np.zeros(2), np.zeros(2, dtype=dtype))
        enc = params.encoders
        self.rw_speed = SpeedEstimator(enc.rw_counts_per_rev, ts, enc.speed_lpf_cutoff_hz)
        self.wheel_speed = SpeedEstimator(enc.wheel_counts_per_rev, ts, enc.speed_lpf_cutoff_hz)
        self.reset()

    def calibrate(self, still_counts: np.ndarray) -> None:
        """Level calibration from raw IMU counts (n, 6) taken upright and at rest.

        The mean accelerometer tilt becomes the zero of the accelerometer angles and the
        mean gyro the starting bias, as a firmware does on a level jig at power-up.
        """
        si = np.asarray(still_counts, dtype=self.dtype) @ self._body_si_per_count.T
        f, w = si[:, :3], si[:, 3:]
        tilts = np.array([tilt_from_specific_force(float(a), float(b), float(c))
                          for a, b, c in f])
        self._set_offsets(tilts.mean(axis=0), w.mean(axis=0)[:2])
        self.reset()

    def set_calibration(self, level_offset: np.ndarray, gyro_offset: np.ndarray) -> None:
        """Use a known level calibration, e.g. one carried in a log's header.

        ``level_offset``: accelerometer (roll, pitch) read when upright [rad];
        ``gyro_offset``: gyro (x, y) zero-rate offsets [rad/s]. Stored with the dtypes
        :meth:`calibrate` gives them, so a calibration copied from another estimator
        reproduces it exactly. The filter state is kept.
        """
        self._set_offsets(np.array(level_offset, dtype=np.float64).reshape(2),
                          np.array(gyro_offset, dtype=self.dtype).reshape(2))

    def _set_offsets(self, level_offset: np.ndarray, gyro_offset: np.ndarray) -> None:
        self._level_offset, self._gyro_offset = level_offset, gyro_offset
        self._offsets = tuple(level_offset.tolist() + gyro_offset.tolist())
        """(level roll, level pitch, gyro x, gyro y) as Python floats, for :meth:`update`."""

    @property
    def body_si_per_count(self) -> np.ndarray:
        """(6, 6) counts -> body-frame SI: (ax, ay, az, gx, gy, gz) [LSB] to
        (fx, fy, fz [m/s²], wx, wy, wz [rad/s]), in the estimator's precision (a copy)."""
        return self._body_si_per_count.copy()

    @property
    def level_offset(self) -> np.ndarray:
        """Accelerometer (roll, pitch) read when upright, from :meth:`calibrate` [rad]."""
        return self._level_offset

    @property
    def gyro_offset(self) -> np.ndarray:
        """Gyro (x, y) zero-rate offset from :meth:`calibrate` [rad/s]."""
        return self._gyro_offset

    def calibration(self) -> tuple[np.ndarray, np.ndarray]:
        """``(level_offset, gyro_offset)`` copies, as :meth:`set_calibration` takes them."""
        return self.level_offset.copy(), self.gyro_offset.copy()

    def body_rates(self, imu_counts: np.ndarray) -> tuple[float, float]:
        """Calibrated gyro (x, y) body rates [rad/s] of one reading, as :meth:`update`
        feeds the filters (before the bias estimate is removed)."""
        _, _, _, wx, wy, _ = self._body_si(imu_counts)
        _, _, gyro_roll, gyro_pitch = self._offsets
        return wx - gyro_roll, wy - gyro_pitch

    def _body_si(self, imu_counts: np.ndarray) -> list[float]:
        """(fx, fy, fz [m/s²], wx, wy, wz [rad/s]) body frame of one reading's counts,
        computed in the estimator's precision."""
        # tolist: the same exact conversion as float() of each numpy scalar, in one call
        return (self._body_si_per_count @ np.asarray(imu_counts, dtype=self.dtype)).tolist()

    def seed(self, x: np.ndarray, imu_counts: np.ndarray, enc_rw: int, enc_wheel: int,
             updates: int) -> None:
        """Resume from an estimate ``x`` (6,) made at a reading, after ``updates`` updates.

        The state an onboard filter is in after it produced ``x`` from this reading:
        angles from ``x``, gyro biases from the calibrated gyro minus the estimated
        rates, the encoder speed filters at the counts and the estimated speeds, and
        the covariances of ``updates`` updates (:meth:`TiltFilters.seed`). The next
        :meth:`update` continues as the onboard filter did.
        """
        x = np.asarray(x, dtype=float)
        rates = self.body_rates(imu_counts)
        self.tilt.seed((float(x[1]), rates[0] - float(x[2]), float(x[4]), rates[1] - float(x[5])),
                       rates, updates)
        for filt, count, speed in ((self.rw_speed, enc_rw, float(x[0])),
                                   (self.wheel_speed, enc_wheel, float(x[3] - x[5]))):
            filt.reset()
            filt.update(int(count))  # takes the count as the previous one
            filt.speed = speed
        self.x = x.copy()

    def reset(self) -> None:
        """Forget the filter state (not the calibration): the next update re-initializes
        from the accelerometer."""
        self.tilt.reset()
        self.rw_speed.reset()
        self.wheel_speed.reset()
        self.x = np.zeros(6)

    def update(self, imu_counts: np.ndarray, enc_rw: int, enc_wheel: int) -> np.ndarray:
        """One control step. ``imu_counts`` are (ax, ay, az, gx, gy, gz) raw LSB.

        Returns the estimate (6,) float64 (values computed in float32 in that mode).
        """
        fx, fy, fz, wx, wy, _ = self._body_si(imu_counts)
        level_roll, level_pitch, gyro_roll, gyro_pitch = self._offsets
        roll_acc, pitch_acc = tilt_from_specific_force(fx, fy, fz)
        roll_acc -= level_roll
        pitch_acc -= level_pitch
        # Per-axis gyro (the classic filter): φ̇ ≈ ω_x, ψ̇ = ω_y. The exact
        # φ̇ = cos ψ ω_x + sin ψ ω_z (twin.kinematics.tilt_rates) would mix the unestimated
        # z-gyro bias into the roll bias as pitch varies; the small-angle error is
        # (1 - cos ψ) φ̇, second order.
        roll_rate_raw = wx - gyro_roll
        pitch_rate_raw = wy - gyro_pitch
        roll, roll_bias, pitch, pitch_bias = self.tilt.step(roll_rate_raw, pitch_rate_raw,
                                                            roll_acc, pitch_acc)
        cast = self.tilt.scalar
        roll_rate = float(cast(roll_rate_raw) - cast(roll_bias))
        pitch_rate = float(cast(pitch_rate_raw) - cast(pitch_bias))
        rw = self.rw_speed.update(int(enc_rw))
        joint = self.wheel_speed.update(int(enc_wheel))
        self.x = np.array([rw, roll, roll_rate, joint + pitch_rate, pitch, pitch_rate])
        return self.x.copy()

    def covariance(self) -> np.ndarray:
        """(4, 4) block-diagonal covariance of [roll, roll bias, pitch, pitch bias]."""
        out = np.zeros((4, 4))
        out[:2, :2] = self.roll_filter.P
        out[2:, 2:] = self.pitch_filter.P
        return out
