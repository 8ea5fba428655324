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
and the filter output is split off as a known input (it depends on the duties only)::

    x[k+1] = F x[k] + G_u u[k] + G_y y[k],     y[k+1] = keep y[k] + (1 − keep) u[k]

Measurements at t_k, ``z = H x + D_y y[k] + D_u u[k−1]`` (the sensors are read before
the new duty acts):

* encoder angle: θr, or the joint θw − ψ, noise one count's ``q²/12``;
* gyro: ``φ̇ + b − τ_g φ̈`` (the DLPF delay τ_g as a first-order lag);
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
        last physics step and the read).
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
    keep: float
    """Duty low-pass: ``y[k+1] = keep y[k] + (1 − keep) u[k]`` (keep 0: y = previous u,
    and G_y, D_y are zero)."""
    x0: np.ndarray
    P0: np.ndarray
    duty: str
    """The run-log duty column that drives this axis."""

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
    paper, pushed, j = _AXIS[axis]
    motor: Motor = params.motor_rw if axis == "roll" else params.motor_wheel
    imu, g, ts = params.imu, params.robot.gravity, params.timing.control_dt
    cols = [STATE_NAMES.index(s) for s in paper]
    speed, angle, rate = paper
    dist = tuple(f"d_{q}" for q in pushed)
    states = ("enc_angle", speed, angle, rate, *dist, "gyro_bias", "level_offset")
    filtered = motor.lpf_cutoff > 0.0
    aug = (*states, "duty_filter") if filtered else states
    ix = {s: i for i, s in enumerate(aug)}
    n = len(aug)
    a = np.zeros((n, n))
    b = np.zeros(n)
    mech = [ix[s] for s in paper]
    a[ix["enc_angle"], ix[speed]] = 1.0
    a[np.ix_(mech, mech)] = model.A[np.ix_(cols, cols)]
    drive = model.B[cols, j]
    if filtered:
        a[mech, ix["duty_filter"]] = drive
        a[ix["duty_filter"], ix["duty_filter"]] = -motor.lpf_cutoff
        b[ix["duty_filter"]] = motor.lpf_cutoff
    else:
        b[mech] = drive
    for d, q in zip(dist, pushed, strict=True):
        for target in _Q_INDEX:
            state = _RATE_OF_Q[target]
            if state in paper:
                a[ix[state], ix[d]] = m_inv[_Q_INDEX[target], _Q_INDEX[q]]
    noise = axis_noise(params)
    # continuous white-noise intensities of the random walks
    qc = np.zeros(n)
    qc[[ix[d] for d in dist]] = settings.disturbance_walk**2
    qc[ix["gyro_bias"]] = noise.q_bias / ts
    qc[ix["level_offset"]] = (imu.accel_bias_walk * 1e-3) ** 2
    phi, gamma, q_d = _discretize(a, b, qc, ts)
    keep_ix = [ix[s] for s in states]
    F = phi[np.ix_(keep_ix, keep_ix)]
    Q = q_d[np.ix_(keep_ix, keep_ix)]
    G_u = gamma[keep_ix]
    G_y = phi[keep_ix, ix["duty_filter"]] if filtered else np.zeros(len(states))
    keep = float(phi[ix["duty_filter"], ix["duty_filter"]]) if filtered else 0.0
    # measurement rows over the augmented state, then split into H and D_y
    h = np.zeros((3, n))
    d_u = np.zeros(3)
    h[0, ix["enc_angle"]] = 1.0
    if axis == "pitch":
        h[0, ix[angle]] = -1.0  # the encoder counts the joint, θw − ψ
    accel_row = {rate: a[ix[rate]]}
    accel_input = {rate: b[ix[rate]]}
    h[1, ix[rate]] = 1.0
    h[1, ix["gyro_bias"]] = 1.0
    gyro_lag, accel_lag = (_read_lag(tau, ts) if imu.dlpf_lag else 0.0
                           for tau in (imu.gyro_delay_s, imu.accel_delay_s))
    h[1] -= gyro_lag * accel_row[rate]
    d_u[1] -= gyro_lag * accel_input[rate]
    rb = params.robot
    if axis == "roll":
        lever = {rate: (rb.wheel_radius + imu.mount_z) / g}
    else:
        lever = {speed: rb.wheel_radius / g, rate: imu.mount_z / g}
    h[2, ix[angle]] = 1.0
    h[2, ix["level_offset"]] = 1.0
    h[2, ix[rate]] -= accel_lag
    for s, arm in lever.items():
        h[2] -= arm * a[ix[s]]
        d_u[2] -= arm * b[ix[s]]
    H = h[:, keep_ix]
    D_y = h[:, ix["duty_filter"]] if filtered else np.zeros(3)
    cpr = (params.encoders.rw_counts_per_rev if axis == "roll"
           else params.encoders.wheel_counts_per_rev)
    count = 2.0 * math.pi / cpr
    R = np.diag([count**2 / 12.0, noise.q_angle / ts**2,
                 noise.r_angle * settings.accel_variance_scale])
    x0 = np.zeros(len(states))
    p0 = np.zeros(len(states))
    p0[states.index(speed)] = motor.supply_voltage / motor.emf_constant
    p0[states.index(angle)] = math.radians(params.run.fall_angle_deg)
    # the first count (the caller's x0), give or take the tilt (the pitch encoder counts
    # θw − ψ)
    p0[states.index("enc_angle")] = math.hypot(count, p0[states.index(angle)])
    p0[states.index(rate)] = math.radians(imu.gyro_range_dps)
    for d in dist:
        p0[states.index(d)] = motor.max_torque
    n_cal = round(params.estimator.calibration_s / ts)
    if calibrated and n_cal > 0:
        p0[states.index("gyro_bias")] = math.sqrt(noise.q_angle / ts**2 / n_cal)
        p0[states.index("level_offset")] = math.sqrt(noise.r_angle / n_cal)
    else:
        p0[states.index("gyro_bias")] = math.sqrt(noise.p0_bias)
        p0[states.index("level_offset")] = imu.accel_bias_sigma * 1e-3
    duty = "duty_rw" if axis == "roll" else "duty_wheel"
    return AxisModel(axis, states, F, Q, G_u, G_y, H, R, d_u, D_y, keep, x0,
                     np.diag(p0**2), duty)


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
