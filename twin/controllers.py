"""Controllers: estimated state in, PWM duties out.

Every controller follows :class:`Controller`: ``reset()`` and
``__call__(x_est) -> duties``, with ``x_est`` the 6-state estimate in
``twin.runlog.STATE_NAMES`` order [rw_speed, roll, roll_rate, wheel_speed, pitch,
pitch_rate] and the duties (2,) [duty_rw, duty_wheel] in [-1, 1]. Index
positions are looked up from the names, not written as numbers.

The paper's DLQR lives with the model (``twin.model``); this module holds the survey's
designs (Vu et al., seed 001): a PID per axis and an LQR per axis on
(angle, rate, wheel angle, wheel rate).

Sign mapping on this robot. The survey's PIDs drive motor *voltage* from the angle
error ``e = r − angle`` with ``r = 0``. On this robot a positive duty accelerates the
body *negatively* in both axes (paper eq. 22: ``B_r[2] = −54.75``, ``B_w[2] = −92.84``),
so a restoring command has the sign of the angle: the voltage is
``V = −s (Kp e + Ki ∫e + Kd ė)`` with ``s = sign(B[rate row])`` = −1, i.e.
``V = Kp φ + Ki ∫φ + Kd φ̇``. :func:`restoring_sign` computes s from the model, so a
model with the other convention flips it automatically. ``ė`` is taken as ``−rate`` from
the gyro (derivative on measurement: no kick, no differentiated noise). Duty is
``V / V_supply`` with the motor's supply voltage.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from twin.lqr import StateFeedback, lqr_gain
from twin.model import derived_model, dlqr_gain, paper_model, zoh
from twin.params import Params
from twin.runlog import STATE_NAMES

_I = {name: i for i, name in enumerate(STATE_NAMES)}
AXES: dict[str, tuple[str, str, str]] = {
    "roll": ("roll", "roll_rate", "rw_speed"),
    "pitch": ("pitch", "pitch_rate", "wheel_speed"),
}
"""Per axis: (angle, rate, wheel speed) state names; roll drives duty_rw, pitch duty_wheel."""


@runtime_checkable
class Controller(Protocol):
    """Estimated state (6,) -> duties (2,) in [-1, 1], with internal state reset."""

    def reset(self) -> None: ...

    def __call__(self, x_est: np.ndarray) -> np.ndarray: ...


def restoring_sign(b_rate: float) -> float:
    """−sign(b): the sign of the command that opposes a positive angle's fall."""
    if b_rate == 0.0:
        raise ValueError("the input has no effect on the angular acceleration")
    return -float(np.sign(b_rate))


@dataclass(frozen=True)
class PidGains:
    """Parallel-form gains on motor voltage: Kp [V/rad], Ki [V/(rad s)], Kd [V s/rad]."""

    kp: float
    ki: float
    kd: float


SURVEY_ROLL_PID = PidGains(kp=120.0, ki=400.0, kd=10.0)
"""Vu et al., eq. (20)."""
SURVEY_PITCH_PID = PidGains(kp=300.0, ki=700.0, kd=30.0)
"""Vu et al., eq. (21)."""


class AxisPid:
    """Discrete parallel PID on one axis, output in volts, with anti-windup.

    ``V_k = σ (Kp θ_k + Kd θ̇_k + I_k)``; the integral is forward Euler,
    ``I_{k+1} = I_k + Ki Ts θ_k``, and is *clamped* (conditional integration): it is
    not advanced when the output is saturated at ±V_max and the error would push it
    further into saturation. σ is the restoring sign.
    """

    def __init__(self, gains: PidGains, ts: float, v_max: float, sign: float) -> None:
        self.g, self.ts, self.v_max, self.sign = gains, ts, v_max, sign
        self.reset()

    def reset(self) -> None:
        """Zero the integral."""
        self.integral = 0.0

    def __call__(self, angle: float, rate: float) -> float:
        """Voltage [V], saturated to ±v_max."""
        v = self.sign * (self.g.kp * angle + self.g.kd * rate + self.integral)
        v_sat = min(self.v_max, max(-self.v_max, v))
        step = self.g.ki * self.ts * angle
        saturated = v != v_sat
        if not (saturated and np.sign(self.sign * step) == np.sign(v)):
            self.integral += step
        return v_sat


class SurveyPid:
    """The survey's two PIDs (roll -> reaction wheel, pitch -> travel wheel)."""

    def __init__(self, ts: float, supply_voltage: tuple[float, float],
                 signs: tuple[float, float], roll: PidGains = SURVEY_ROLL_PID,
                 pitch: PidGains = SURVEY_PITCH_PID) -> None:
        self.supply = supply_voltage
        self.roll = AxisPid(roll, ts, supply_voltage[0], signs[0])
        self.pitch = AxisPid(pitch, ts, supply_voltage[1], signs[1])

    def reset(self) -> None:
        """Zero both integrals."""
        self.roll.reset()
        self.pitch.reset()

    def __call__(self, x_est: np.ndarray) -> np.ndarray:
        v_r = self.roll(x_est[_I["roll"]], x_est[_I["roll_rate"]])
        v_w = self.pitch(x_est[_I["pitch"]], x_est[_I["pitch_rate"]])
        return np.array([v_r / self.supply[0], v_w / self.supply[1]])


SURVEY_Q = np.diag([350.0, 10.0, 100.0, 10.0])
"""Vu et al., eqs. (30), (41): weights on (angle, rate, wheel angle, wheel rate)."""
SURVEY_R = np.array([[1.0]])
"""Vu et al.: R = 1 on the motor voltage."""


def augment_with_wheel_angle(a3: np.ndarray, b3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Paper axis model on [wheel speed, angle, rate] -> [angle, rate, wheel angle, wheel speed].

    The paper's model (eqs. 17–22) drops the wheel angles; the survey's LQR weighs one.
    The added state is the integral of the wheel speed, ``d(θ)/dt = θ̇``, which nothing
    else depends on. Returns (A4 (4, 4), B4 (4, 1)).
    """
    order = [1, 2, 0]  # angle, rate, wheel speed in the paper's per-axis order
    a = np.zeros((4, 4))
    b = np.zeros((4, 1))
    idx = [0, 1, 3]
    for i_new, i_old in zip(idx, order, strict=True):
        for j_new, j_old in zip(idx, order, strict=True):
            a[i_new, j_new] = a3[i_old, j_old]
        b[i_new, 0] = b3[i_old, 0] if b3.ndim == 2 else b3[i_old]
    a[2, 3] = 1.0
    return a, b


def axis_lqr_gain(a3: np.ndarray, b3_duty: np.ndarray, supply_voltage: float, ts: float,
                  q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """An LQR gain (1, 4) [V per state unit] for one axis on (angle, rate, wheel angle,
    wheel speed).

    ``a3, b3_duty`` are the axis's continuous model on [wheel speed, angle, rate] with
    the duty as input (paper eqs. 20–22 or the derived model); the survey's input is
    volts, so ``B_V = B_duty / V_supply``. Augmented with the wheel angle, ZOH at ``ts``,
    DLQR with weights ``q`` (4, 4) and ``r`` (1, 1).
    """
    a4, b4 = augment_with_wheel_angle(a3, b3_duty / supply_voltage)
    phi, gamma = zoh(a4, b4, ts)
    return dlqr_gain(phi, gamma, q, r)


def survey_lqr_gain(a3: np.ndarray, b3_duty: np.ndarray, supply_voltage: float,
                    ts: float) -> np.ndarray:
    """The survey's LQR gain for one axis: :func:`axis_lqr_gain` with
    ``Q = diag(350, 10, 100, 10)``, ``R = 1``."""
    return axis_lqr_gain(a3, b3_duty, supply_voltage, ts, SURVEY_Q, SURVEY_R)


class SurveyLqr:
    """Per-axis state feedback on (angle, rate, wheel angle, wheel speed), volts -> duty.

    The wheel angle is not in the estimate; the controller integrates the estimated
    wheel speed, ``θ_{k+1} = θ_k + Ts θ̇_k`` (forward Euler), from 0 at reset.
    """

    def __init__(self, k_roll: np.ndarray, k_pitch: np.ndarray, ts: float,
                 supply_voltage: tuple[float, float]) -> None:
        self.k = (np.asarray(k_roll, float).reshape(4), np.asarray(k_pitch, float).reshape(4))
        self.ts = ts
        self.supply = supply_voltage
        self.reset()

    def reset(self) -> None:
        """Wheel angles back to 0."""
        self.wheel_angle = np.zeros(2)

    def __call__(self, x_est: np.ndarray) -> np.ndarray:
        out = np.zeros(2)
        for i, axis in enumerate(("roll", "pitch")):
            angle, rate, speed = (x_est[_I[n]] for n in AXES[axis])
            z = np.array([angle, rate, self.wheel_angle[i], speed])
            volts = -float(self.k[i] @ z)
            out[i] = np.clip(volts / self.supply[i], -1.0, 1.0)
            self.wheel_angle[i] += self.ts * speed
        return out


ROLL = slice(0, 3)
PITCH = slice(3, 6)
CONTROLLERS: tuple[str, ...] = ("lqr", "pid", "survey-lqr")


def make_controller(name: str, params: Params) -> Callable[[np.ndarray], np.ndarray]:
    """A controller by CLI name.

    ``lqr``: the paper's DLQR (``twin.lqr``, gain per ``params.lqr.gain_source``);
    ``pid``: the survey's PIDs; ``survey-lqr``: the survey's Q, R designed on the
    model ``params.lqr.gain_source`` names ('printed' falls back to the paper model).
    """
    if name == "lqr":
        return StateFeedback(lqr_gain(params))
    ts = params.timing.control_dt
    supply = (params.motor_rw.supply_voltage, params.motor_wheel.supply_voltage)
    model = derived_model(params) if params.lqr.gain_source == "derived" else paper_model()
    if name == "pid":
        signs = (restoring_sign(model.B[2, 0]), restoring_sign(model.B[5, 1]))
        return SurveyPid(ts, supply, signs)
    if name == "survey-lqr":
        k_r = survey_lqr_gain(model.A[ROLL, ROLL], model.B[ROLL, 0:1], supply[0], ts)
        k_p = survey_lqr_gain(model.A[PITCH, PITCH], model.B[PITCH, 1:2], supply[1], ts)
        return SurveyLqr(k_r, k_p, ts, supply)
    raise ValueError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {name!r}")
