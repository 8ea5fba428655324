"""The state-space model of the reference smoother: one tilt axis, from the parameters.

The twin's linearized model (:func:`twin.model.derived_model`, eqs. 17–22 with the
consistent forces) splits into a roll and a pitch block; each axis gets the states::

    roll:   [θr, θ̇r, φ, φ̇, d_φ, b_x, ℓ_φ]
    pitch:  [θw, θ̇w, ψ, ψ̇, d_w, d_ψ, b_y, ℓ_ψ]

θr, θw are the wheel angles (the reaction wheel relative to the body, the travel wheel
relative to the ground) the encoders count; d are generalized disturbance forces [N m]
on φ, or on θw and ψ (a push, or anything the model lacks), entering the accelerations
through the inverse mass matrix at upright and modelled as random walks; b is the gyro's
zero-rate bias, ℓ the accelerometer's level offset, both random walks with the sensor's
own walk (:class:`twin.sensor_params.Imu`). Continuous dynamics ``ẋ = A x + B u``; a
motor with a duty low-pass (eq. 1, ``lpf_cutoff``) takes the filter's output
``ẏ = a (u − y)`` instead of u. Zero-order hold at the control period, Van Loan for Q,
and the filter output is split off as a known input (it depends on the duties only; the
caller takes it from the twin's own actuator,
:func:`telemetry.replay.events.duty_at_period_starts`)::

    x[k+1] = F x[k] + G_u u[k] + G_y y[k]

Measurements at t_k, ``z = H x + D_y y[k] + D_u u[k−1]`` (the sensors are read before
the new duty acts):

* encoder angle: θr, or the joint θw − ψ, noise one count's ``q²/12``;
* gyro: ``φ̇ + b − τ_g φ̈``, τ_g the DLPF's delay as the IMU model applies it (a
  first-order lag stepped once per read: a fraction of a microsecond at 100 Hz);
* accelerometer tilt (:func:`twin.kinematics.tilt_from_specific_force` minus the level
  calibration): the specific force at the IMU, linearized at upright (twin frame,
  ``R = Rx(φ) Ry(ψ)``, IMU at height ``imu.mount_z`` above the axle, axle at R_w)::

      f_x ≈ −g ψ + R_w θ̈w + m_z ψ̈,    f_y ≈ g φ − (R_w + m_z) φ̈

  so the roll tilt is ``φ + ℓ − (R_w + m_z) φ̈ / g`` and the pitch tilt
  ``ψ + ℓ − (R_w θ̈w + m_z ψ̈) / g``, minus ``τ_a`` times the rate, with φ̈, θ̈w, ψ̈ the
  model's rows (disturbances included). Noise: the estimator's accelerometer variance
  (:func:`twin.estimator.axis_noise`) times :attr:`SmootherSettings.accel_variance_scale`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from twin.estimator import axis_noise
from twin.model import LinearModel, UnicycleDynamics, derived_model
from twin.params import Motor, Params
from twin.runlog import STATE_NAMES

AXES: tuple[str, ...] = ("roll", "pitch")
MEASUREMENTS: tuple[str, ...] = ("encoder", "gyro", "accel")


@dataclass(frozen=True)
class SmootherSettings:
    """What the model cannot take from the parameters: how far it may be wrong.

    Attributes
    ----------
    disturbance_walk
        Random-walk intensity of each generalized disturbance force [N m/√s]: how fast
        unmodelled forces (pushes, parameter error) may change. Chosen by
        ``benchmarks/smoother_accuracy.py`` (docs/replay.md).
    accel_variance_scale
        The accelerometer tilt's variance over its sensor noise: what the linearized
        specific force leaves unexplained (second-order terms, the 0.5 ms between the
        last physics step and the read). The angles hardly depend on it (1 to 3 give the
        same within 0.002° in ``benchmarks/smoother_accuracy.py``).
    """

    disturbance_walk: float = 1.0
    accel_variance_scale: float = 1.5


@dataclass(frozen=True)
class AxisModel:
    """One axis's discrete model (module docstring); vectors are (dim_x,) or (dim_z,)."""

    axis: str
    states: tuple[str, ...]
    F: np.ndarray
    Q: np.ndarray
    G_u: np.ndarray
    G_y: np.ndarray
    H: np.ndarray
    R: np.ndarray
    D_u: np.ndarray
    D_y: np.ndarray
    x0: np.ndarray
    P0: np.ndarray

    def index(self, state: str) -> int:
        """Position of a state by name."""
        return self.states.index(state)


_AXIS = {
    # paper states (speed, angle, rate), generalized coordinates the disturbances act on
    "roll": (("rw_speed", "roll", "roll_rate"), ("roll",), 0),
    "pitch": (("wheel_speed", "pitch", "pitch_rate"), ("wheel", "pitch"), 1),
}
_Q_INDEX = {"rw": 0, "roll": 1, "wheel": 2, "pitch": 3}
"""Generalized coordinates q = [θr, φ, θw, ψ] of :class:`twin.model.UnicycleDynamics`."""
_RATE_OF_Q = {"rw": "rw_speed", "roll": "roll_rate", "wheel": "wheel_speed",
              "pitch": "pitch_rate"}


def axis_models(params: Params, *, calibrated: bool,
                settings: SmootherSettings | None = None) -> dict[str, AxisModel]:
    """Both axes' smoother models (:data:`AXES` order) from ``params``.

    ``calibrated``: the gyro and accelerometer readings have the log's level calibration
    removed, so the priors of b and ℓ are the calibration's own averaging error
    (``estimator.calibration_s`` of readings); otherwise the sensor's residual bias
    spread (``imu.gyro_bias_sigma``, ``imu.accel_bias_sigma``).
    """
    settings = settings or SmootherSettings()
    model = derived_model(params)
    m_inv = np.linalg.inv(UnicycleDynamics(params).mass_matrix(np.zeros(4)))
    return {axis: _axis_model(params, axis, model, m_inv, calibrated, settings)
            for axis in AXES}


def _axis_model(params: Params, axis: str, model: LinearModel, m_inv: np.ndarray,
                calibrated: bool, settings: SmootherSettings) -> AxisModel:
    """One axis's model; ``model`` the linearized twin, ``m_inv`` the inverse mass
    matrix at upright (q = [θr, φ, θw, ψ])."""
    paper, pushed, _ = _AXIS[axis]
    dist = tuple(f"d_{q}" for q in pushed)
    states = ("enc_angle", *paper, *dist, "gyro_bias", "level_offset")
    motor = _motor(params, axis)
    filtered = motor.lpf_cutoff > 0.0
    aug = (*states, "duty_filter") if filtered else states
    ix = {s: i for i, s in enumerate(aug)}
    a, b, qc = _continuous(params, axis, model, m_inv, ix, settings)
    ts = params.timing.control_dt
    phi, gamma, q_d = _discretize(a, b, qc, ts)
    h, d_u = _measurement_rows(params, axis, a, b, ix)
    keep_ix = [ix[s] for s in states]
    if filtered:
        f = ix["duty_filter"]
        G_y, D_y = phi[keep_ix, f], h[:, f]
    else:
        G_y, D_y = np.zeros(len(states)), np.zeros(len(MEASUREMENTS))
    x0, p0 = _prior(params, axis, states, calibrated)
    return AxisModel(axis, states, phi[np.ix_(keep_ix, keep_ix)],
                     q_d[np.ix_(keep_ix, keep_ix)], gamma[keep_ix], G_y, h[:, keep_ix],
                     _measurement_noise(params, axis, settings), d_u, D_y, x0,
                     np.diag(p0**2))


def _motor(params: Params, axis: str) -> Motor:
    return params.motor_rw if axis == "roll" else params.motor_wheel


def _continuous(params: Params, axis: str, model: LinearModel, m_inv: np.ndarray,
                ix: dict[str, int], settings: SmootherSettings
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``ẋ = A x + B u`` over the states ``ix`` (the duty filter's, if any, last) and
    the white-noise intensities of the random walks (diagonal)."""
    paper, pushed, j = _AXIS[axis]
    motor = _motor(params, axis)
    n = len(ix)
    a, b = np.zeros((n, n)), np.zeros(n)
    cols = [STATE_NAMES.index(s) for s in paper]
    mech = [ix[s] for s in paper]
    a[ix["enc_angle"], ix[paper[0]]] = 1.0  # the encoder angle integrates the speed
    a[np.ix_(mech, mech)] = model.A[np.ix_(cols, cols)]
    drive = model.B[cols, j]
    if "duty_filter" in ix:  # eq. 1: the motor takes the filtered duty
        a[mech, ix["duty_filter"]] = drive
        a[ix["duty_filter"], ix["duty_filter"]] = -motor.lpf_cutoff
        b[ix["duty_filter"]] = motor.lpf_cutoff
    else:
        b[mech] = drive
    for q in pushed:  # generalized force on q -> accelerations M⁻¹ e_q
        for target, state in _RATE_OF_Q.items():
            if state in paper:
                a[ix[state], ix[f"d_{q}"]] = m_inv[_Q_INDEX[target], _Q_INDEX[q]]
    noise = axis_noise(params)
    qc = np.zeros(n)
    qc[[ix[f"d_{q}"] for q in pushed]] = settings.disturbance_walk**2
    qc[ix["gyro_bias"]] = noise.q_bias / params.timing.control_dt
    qc[ix["level_offset"]] = (params.imu.accel_bias_walk * 1e-3) ** 2
    return a, b, qc


def _measurement_rows(params: Params, axis: str, a: np.ndarray, b: np.ndarray,
                      ix: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Rows of :data:`MEASUREMENTS` over the states ``ix`` and their direct duty term
    (module docstring); an acceleration is its row of ``A`` (and ``B``)."""
    speed, angle, rate = _AXIS[axis][0]
    imu, g, rb = params.imu, params.robot.gravity, params.robot
    ts = params.timing.control_dt
    gyro_lag, accel_lag = (_read_lag(tau, ts) if imu.dlpf_lag else 0.0
                           for tau in (imu.gyro_delay_s, imu.accel_delay_s))
    h, d_u = np.zeros((len(MEASUREMENTS), len(ix))), np.zeros(len(MEASUREMENTS))
    encoder, gyro, accel = (MEASUREMENTS.index(m) for m in ("encoder", "gyro", "accel"))
    h[encoder, ix["enc_angle"]] = 1.0
    if axis == "pitch":
        h[encoder, ix[angle]] = -1.0  # the encoder counts the joint, θw − ψ
    # gyro: rate + bias − τ_g (rate)˙
    h[gyro, ix[rate]] = 1.0
    h[gyro, ix["gyro_bias"]] = 1.0
    h[gyro] -= gyro_lag * a[ix[rate]]
    d_u[gyro] -= gyro_lag * b[ix[rate]]
    # accelerometer tilt: angle + level − (lever arms × accelerations) / g − τ_a rate
    if axis == "roll":
        levers = {rate: rb.wheel_radius + imu.mount_z}
    else:
        levers = {speed: rb.wheel_radius, rate: imu.mount_z}
    h[accel, ix[angle]] = 1.0
    h[accel, ix["level_offset"]] = 1.0
    h[accel, ix[rate]] -= accel_lag
    for state, arm in levers.items():
        h[accel] -= arm / g * a[ix[state]]
        d_u[accel] -= arm / g * b[ix[state]]
    return h, d_u


def _measurement_noise(params: Params, axis: str, settings: SmootherSettings) -> np.ndarray:
    """R: one encoder count's quantization, the gyro's and the accelerometer tilt's noise
    (:func:`twin.estimator.axis_noise`), the latter scaled by the settings."""
    noise, ts = axis_noise(params), params.timing.control_dt
    return np.diag([_count_rad(params, axis) ** 2 / 12.0, noise.q_angle / ts**2,
                    noise.r_angle * settings.accel_variance_scale])


def _count_rad(params: Params, axis: str) -> float:
    """One encoder count of the axis's wheel [rad]."""
    enc = params.encoders
    return 2.0 * math.pi / (enc.rw_counts_per_rev if axis == "roll"
                            else enc.wheel_counts_per_rev)


def _prior(params: Params, axis: str, states: tuple[str, ...], calibrated: bool
           ) -> tuple[np.ndarray, np.ndarray]:
    """Prior mean (zeros; the caller sets the encoder angle from the first count) and
    standard deviations: the tilt within the fall angle, the rate within the gyro's full
    scale, the wheel within the motor's no-load speed, the disturbances within the
    motor's torque limit, the biases as :func:`axis_models` says."""
    speed, angle, rate = _AXIS[axis][0]
    motor, imu = _motor(params, axis), params.imu
    noise, ts = axis_noise(params), params.timing.control_dt
    sd = dict.fromkeys(states, 0.0)
    sd[speed] = motor.supply_voltage / motor.emf_constant  # no-load speed
    sd[angle] = math.radians(params.run.fall_angle_deg)
    # the first count, give or take the tilt (the pitch encoder counts θw − ψ)
    sd["enc_angle"] = math.hypot(_count_rad(params, axis), sd[angle])
    sd[rate] = math.radians(imu.gyro_range_dps)
    for s in states:
        if s.startswith("d_"):
            sd[s] = motor.max_torque
    n_cal = round(params.estimator.calibration_s / ts)
    if calibrated and n_cal > 0:
        sd["gyro_bias"] = math.sqrt(noise.q_angle / ts**2 / n_cal)
        sd["level_offset"] = math.sqrt(noise.r_angle / n_cal)
    else:
        sd["gyro_bias"] = math.sqrt(noise.p0_bias)
        sd["level_offset"] = imu.accel_bias_sigma * 1e-3
    return np.zeros(len(states)), np.array([sd[s] for s in states])


def _read_lag(tau: float, ts: float) -> float:
    """Delay [s] of the DLPF as the IMU model applies it: a first-order lag of time
    constant ``tau`` stepped once per read (:class:`twin.imu.Mpu6050`), whose delay at
    low frequencies is ``Ts keep / (1 − keep)``, ``keep = e^{−Ts/τ}``."""
    if tau <= 0.0:
        return 0.0
    keep = math.exp(-ts / tau)
    return ts * keep / (1.0 - keep)


def _discretize(a: np.ndarray, b: np.ndarray, qc: np.ndarray, ts: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH ``Φ, Γ`` and ``Q_d = ∫₀^Ts e^{Aτ} Q_c e^{Aᵀτ} dτ`` (Q_c diagonal) in one
    matrix exponential: Van Loan's ``expm([[-Ã, Q̃], [0, Ãᵀ]] Ts) = [[·, Φ̃⁻¹ Q̃_d], [0, Φ̃ᵀ]]``
    of the system with the held input as an extra, noise-free state
    (``Ã = [[A, B], [0, 0]]``, whose ``Φ̃ = [[Φ, Γ], [0, 1]]``)."""
    n = len(a)
    a_held = np.zeros((n + 1, n + 1))
    a_held[:n, :n], a_held[:n, n] = a, b
    m = n + 1
    vl = np.zeros((2 * m, 2 * m))
    vl[:m, :m], vl[m:, m:] = -a_held, a_held.T
    vl[:n, m:m + n] = np.diag(qc)
    ev = scipy.linalg.expm(vl * ts)
    phi_held = ev[m:, m:].T
    q_d = (phi_held @ ev[:m, m:])[:n, :n]
    return phi_held[:n, :n], phi_held[:n, n], 0.5 * (q_d + q_d.T)
