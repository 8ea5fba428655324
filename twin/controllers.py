"""Controller design and controllers: estimated state in, PWM duties out.

In the manner of python-control's ``statefbk``: the design steps are pure functions
returning arrays, and the controllers are small classes built from their results.

Design (paper: Neves & Angélico; survey: Vu et al.)

* :func:`zoh`, :func:`discretize`: exact zero-order hold (paper eqs. 23–29);
* :func:`bryson_weights`: Bryson's rule for Q and R (eqs. 34–36);
* :func:`dlqr`: the discrete LQR gain and the Riccati solution (eqs. 30–33);
* :func:`design_lqr`: the paper's chain (ZOH at the control period, Bryson, DLQR);
* :func:`augment_with_wheel_angle`, :func:`axis_lqr_gain`: the survey's per-axis LQR on
  (angle, rate, wheel angle, wheel speed);
* :data:`SURVEY_ROLL_PID`, :data:`SURVEY_PITCH_PID`, :func:`restoring_sign`: the
  survey's PID gains and the sign that makes them restoring on this robot.

Controllers follow :class:`Controller`: ``reset()`` and ``__call__(x_est) -> duties``,
with ``x_est`` the 6-state estimate in ``twin.runlog.STATE_NAMES`` order and the duties
(2,) [duty_rw, duty_wheel] in [-1, 1]. States and inputs are looked up by name through
the axes of :mod:`twin.model` (:data:`twin.model.AXES`), never written as numbers.
:func:`make_controller` is the one place a controller is built from its name, for the
command line, the loop, replay and studies.

Sign mapping on this robot. The survey's PIDs drive motor *voltage* from the angle
error ``e = r − angle`` with ``r = 0``. On this robot a positive duty accelerates the
body *negatively* in both axes (paper eq. 22: ``B_r[φ̇] = −54.75``, ``B_w[ψ̇] = −92.84``),
so a restoring command has the sign of the angle: the voltage is
``V = −s (Kp e + Ki ∫e + Kd ė)`` with ``s = sign(B[rate, input])`` = −1, i.e.
``V = Kp φ + Ki ∫φ + Kd φ̇``. :func:`restoring_sign` computes s from the model, so a
model with the other convention flips it automatically. ``ė`` is taken as ``−rate`` from
the gyro (derivative on measurement: no kick, no differentiated noise). Duty is
``V / V_supply`` with the motor's supply voltage.

Designed gains kept between runs live in a :class:`DesignCache` the caller can pass,
clear or do without (:data:`DESIGNS` is the default one); a run's log is the same bytes
either way (``tests/test_controllers.py``).

SciPy's two calls of the design (the matrix exponential of :func:`zoh`, the Riccati
solve of :func:`dlqr`) run with BLAS on the calling thread only (:func:`serial_blas`).
"""

from __future__ import annotations

import contextlib
import functools
import threading
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.linalg
from threadpoolctl import ThreadpoolController

from twin.model import (
    PAPER_K_PITCH,
    PAPER_K_ROLL,
    PITCH,
    ROLL,
    LinearModel,
    derived_model,
    paper_model,
)
from twin.params import Lqr, Params
from twin.runlog import INPUT_NAMES, STATE_NAMES

CONTROLLERS: tuple[str, ...] = ("lqr", "pid", "survey-lqr")
"""The controllers :func:`make_controller` builds by name."""


# --- design: discretization and the paper's DLQR ------------------------------------


@functools.cache
def _blas_libraries() -> ThreadpoolController:
    """The BLAS libraries NumPy and SciPy loaded (found once: a search costs ~2 ms)."""
    return ThreadpoolController()


_SERIAL_BLAS = threading.RLock()
"""Held while BLAS is limited: the limit is the process's, so two threads limiting it at
once would leave it at one thread (the second would restore the first's limit). Reentrant:
a limited block may hold another."""


@contextlib.contextmanager
def serial_blas() -> Iterator[None]:
    """A block in which BLAS runs on the calling thread only.

    OpenBLAS hands even the design's tiny problems (6×6 and 8×8) to its worker threads,
    which then busy-wait up to 2²⁸ CPU cycles (OpenBLAS's default ``THREAD_TIMEOUT``,
    0.13 s at 2 GHz) before sleeping: on the shared 2-core machine the design's two SciPy
    calls took 62 ms of the other threads' CPU time and 8.3 ms of the caller's, against
    none and 2.4 ms serially (``lqr_design_ms`` of ``benchmarks/bench_pieces.py``): CPU
    taken from whatever else runs there (a study's other worker, the rest of the run).
    Serial, the design gives the same bits (``tests/test_model.py`` compares it with
    python-control and ``scipy.signal``, which run unlimited).
    """
    with _SERIAL_BLAS, _blas_libraries().limit(limits=1, user_api="blas"):
        yield


@dataclass(frozen=True)
class DiscreteModel:
    """``x[n+1] = Φ x[n] + Γ u[n]`` at sample time ``ts`` [s]."""

    name: str
    Phi: np.ndarray
    Gamma: np.ndarray
    ts: float


def zoh(a: np.ndarray, b: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order hold at ``ts`` [s]: ``expm([[A, B], [0, 0]] ts) = [[Φ, Γ], [0, I]]``.

    ``tests/test_model.py`` checks it bit for bit against ``scipy.signal.cont2discrete``.
    """
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    with serial_blas():
        e = scipy.linalg.expm(aug * ts)
    return e[:n, :n], e[:n, n:]


def discretize(model: LinearModel, ts: float) -> DiscreteModel:
    """:func:`zoh` of a linear model (paper eqs. 23–29)."""
    phi, gamma = zoh(model.A, model.B, ts)
    return DiscreteModel(model.name, phi, gamma, ts)


def bryson_weights(lqr: Lqr) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's rule (eqs. 34–36): Q_ii = 1/x_i,max², R_jj = 1/u_j,max².

    Exact values, not the rounded ones printed in eq. 36: 1/(118 rpm in rad/s)²,
    1/(15° in rad)², 1/(10 rad/s)², in each axis's order (wheel speed, angle, rate).
    """
    speed = lqr.max_motor_speed_rpm * 2.0 * np.pi / 60.0
    angle = np.deg2rad(lqr.max_angle_deg)
    per_axis = [1.0 / speed**2, 1.0 / angle**2, 1.0 / lqr.max_rate**2]
    q = np.diag(per_axis * 2)
    r = np.eye(2) / lqr.max_duty**2
    return q, r


def dlqr(phi: np.ndarray, gamma: np.ndarray, q: np.ndarray,
         r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR (eqs. 30–33): the gain K of ``u = −K x`` and the Riccati solution P.

    P solves ``P = Φᵀ P Φ − Φᵀ P Γ (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ + Q`` (SciPy's DARE) and
    ``K = (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ``; the cost of the closed loop from x₀ is x₀ᵀ P x₀.
    The computation python-control's ``dlqr`` makes, with SciPy's ``solve`` for K as it
    uses (NumPy's ``solve`` links another BLAS build and can differ in the last bit):
    ``tests/test_model.py`` checks the two agree bit for bit. SciPy is called directly
    because importing python-control takes over a second (it imports SciPy's signal
    module and matplotlib), longer than a whole 10 s run of the twin.
    """
    with serial_blas():
        p = scipy.linalg.solve_discrete_are(phi, gamma, q, r)
        k = scipy.linalg.solve(gamma.T @ p @ gamma + r, gamma.T @ p @ phi)
    return k, p


@dataclass(frozen=True)
class LqrDesign:
    """A model, its ZOH discretization, the Bryson weights, the DLQR gain and P."""

    model: LinearModel
    discrete: DiscreteModel
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    P: np.ndarray


def design_lqr(model: LinearModel, params: Params) -> LqrDesign:
    """The paper's design chain: ZOH at the control period, Bryson Q and R, DLQR."""
    disc = discretize(model, params.timing.control_dt)
    q, r = bryson_weights(params.lqr)
    k, p = dlqr(disc.Phi, disc.Gamma, q, r)
    return LqrDesign(model, disc, q, r, k, p)


def printed_gain() -> np.ndarray:
    """K of eq. 38 as published (four decimals), 2×6."""
    k = np.zeros((len(INPUT_NAMES), len(STATE_NAMES)))
    k[ROLL.input_index, ROLL.indices] = PAPER_K_ROLL
    k[PITCH.input_index, PITCH.indices] = PAPER_K_PITCH
    return k


def design_model(params: Params) -> LinearModel:
    """The model ``params.lqr.gain_source`` names: the paper's, or the derived one
    ('printed' designs nothing; the survey's controllers then use the paper's model)."""
    return derived_model(params) if params.lqr.gain_source == "derived" else paper_model()


def lqr_gain_of(params: Params) -> np.ndarray:
    """The 'lqr' controller's gain per ``params.lqr.gain_source`` (2×6), designed now."""
    if params.lqr.gain_source == "printed":
        return printed_gain()
    return design_lqr(design_model(params), params).K


class DesignCache:
    """Designed LQR gains kept between runs, by parameter set (least recently used out).

    A study makes one controller per run, mostly with the same parameters; the design
    (a linearization and a Riccati solve, a few ms) is done once per parameter set.
    Gains are returned as new arrays, so a caller cannot change the kept one. What a run
    computes does not depend on whether its gain came from here.

    Parameters
    ----------
    maxsize
        Parameter sets kept.
    """

    def __init__(self, maxsize: int = 16) -> None:
        self.maxsize = maxsize
        self._gains: OrderedDict[Params, np.ndarray] = OrderedDict()

    def __len__(self) -> int:
        return len(self._gains)

    def lqr_gain(self, params: Params) -> np.ndarray:
        """:func:`lqr_gain_of` ``params``, designed on the first call for them."""
        gain = self._gains.get(params)
        if gain is None:
            gain = lqr_gain_of(params)
            self._gains[params] = gain
            if len(self._gains) > self.maxsize:
                self._gains.popitem(last=False)
        else:
            self._gains.move_to_end(params)
        return gain.copy()

    def clear(self) -> None:
        """Forget every kept gain."""
        self._gains.clear()


DESIGNS = DesignCache()
"""The default :class:`DesignCache` of :func:`lqr_gain` and :func:`make_controller`
(``DESIGNS.clear()`` empties it; ``designs=None`` designs afresh)."""


def lqr_gain(params: Params, designs: DesignCache | None = DESIGNS) -> np.ndarray:
    """The 'lqr' controller's gain (2×6, a new array), from ``designs`` when given."""
    return designs.lqr_gain(params) if designs is not None else lqr_gain_of(params)


# --- design: the survey's PID and per-axis LQR --------------------------------------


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

AXIS_ORDER: tuple[str, ...] = ("wheel_speed", "angle", "rate")
"""A paper axis model's state order (eqs. 20–22; :attr:`twin.model.Axis.states`)."""
AUGMENTED_ORDER: tuple[str, ...] = ("angle", "rate", "wheel_angle", "wheel_speed")
"""The survey LQR's state order per axis (Vu et al., eqs. 29–30)."""


@dataclass(frozen=True)
class SurveyWeights:
    """The survey LQR's weights per axis: Q's diagonal on :data:`AUGMENTED_ORDER` and R
    on the motor voltage (Vu et al., eqs. 30, 41: Q = diag(350, 10, 100, 10), R = 1)."""

    q_roll: tuple[float, float, float, float] = (350.0, 10.0, 100.0, 10.0)
    q_pitch: tuple[float, float, float, float] = (350.0, 10.0, 100.0, 10.0)
    r_roll: float = 1.0
    r_pitch: float = 1.0


SURVEY_WEIGHTS = SurveyWeights()
"""The survey's weights, the same on both axes."""


def augment_with_wheel_angle(a3: np.ndarray, b3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An axis model on :data:`AXIS_ORDER` -> on :data:`AUGMENTED_ORDER`.

    The paper's model (eqs. 17–22) drops the wheel angles; the survey's LQR weighs one.
    The added state is the integral of the wheel speed, ``d(θ)/dt = θ̇``, which nothing
    else depends on. Returns (A4 (4, 4), B4 (4, 1)).
    """
    at = [AUGMENTED_ORDER.index(name) for name in AXIS_ORDER]
    a = np.zeros((4, 4))
    b = np.zeros((4, 1))
    a[np.ix_(at, at)] = a3
    b[at, 0] = np.ravel(b3)
    a[AUGMENTED_ORDER.index("wheel_angle"), AUGMENTED_ORDER.index("wheel_speed")] = 1.0
    return a, b


def axis_lqr_gain(a3: np.ndarray, b3_duty: np.ndarray, supply_voltage: float, ts: float,
                  q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """An LQR gain (1, 4) [V per state unit] for one axis on :data:`AUGMENTED_ORDER`.

    ``a3, b3_duty`` are the axis's continuous model on :data:`AXIS_ORDER` with the duty
    as input (paper eqs. 20–22 or the derived model); the survey's input is volts, so
    ``B_V = B_duty / V_supply``. Augmented with the wheel angle, ZOH at ``ts``, DLQR with
    weights ``q`` (4, 4) and ``r`` (1, 1).
    """
    a4, b4 = augment_with_wheel_angle(a3, b3_duty / supply_voltage)
    phi, gamma = zoh(a4, b4, ts)
    return dlqr(phi, gamma, q, r)[0]


def survey_lqr_gain(a3: np.ndarray, b3_duty: np.ndarray, supply_voltage: float,
                    ts: float) -> np.ndarray:
    """The survey's LQR gain for one axis: :func:`axis_lqr_gain` with
    ``Q = diag(350, 10, 100, 10)``, ``R = 1``."""
    w = SURVEY_WEIGHTS
    return axis_lqr_gain(a3, b3_duty, supply_voltage, ts, np.diag(w.q_roll),
                         np.array([[w.r_roll]]))


# --- controllers ---------------------------------------------------------------------


@runtime_checkable
class Controller(Protocol):
    """Estimated state (6,) -> duties (2,) in [-1, 1], with internal state reset."""

    def reset(self) -> None: ...

    def __call__(self, x_est: np.ndarray) -> np.ndarray: ...


class StateFeedback:
    """``u = clip(−K x, −1, 1)``: duties from the 6-state (estimate) in the paper's order."""

    name = "lqr"

    def __init__(self, gain: np.ndarray) -> None:
        self.K = np.array(gain, dtype=float)
        self.K.flags.writeable = False
        if self.K.shape != (len(INPUT_NAMES), len(STATE_NAMES)):
            raise ValueError(f"state-feedback gain must be 2x6, got {self.K.shape}")

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Duties [duty_rw, duty_wheel] in [-1, 1] for state ``x``."""
        return np.clip(-self.K @ x, -1.0, 1.0)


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

    name = "pid"

    def __init__(self, ts: float, supply_voltage: tuple[float, float],
                 signs: tuple[float, float], roll: PidGains = SURVEY_ROLL_PID,
                 pitch: PidGains = SURVEY_PITCH_PID) -> None:
        self.supply = supply_voltage
        self.roll = AxisPid(roll, ts, supply_voltage[0], signs[0])
        self.pitch = AxisPid(pitch, ts, supply_voltage[1], signs[1])
        self._roll = (STATE_NAMES.index(ROLL.angle), STATE_NAMES.index(ROLL.rate))
        self._pitch = (STATE_NAMES.index(PITCH.angle), STATE_NAMES.index(PITCH.rate))

    def reset(self) -> None:
        """Zero both integrals."""
        self.roll.reset()
        self.pitch.reset()

    def __call__(self, x_est: np.ndarray) -> np.ndarray:
        v_r = self.roll(x_est[self._roll[0]], x_est[self._roll[1]])
        v_w = self.pitch(x_est[self._pitch[0]], x_est[self._pitch[1]])
        return np.array([v_r / self.supply[0], v_w / self.supply[1]])


class SurveyLqr:
    """Per-axis state feedback on :data:`AUGMENTED_ORDER`, volts -> duty.

    The wheel angle is not in the estimate; the controller integrates the estimated
    wheel speed, ``θ_{k+1} = θ_k + Ts θ̇_k`` (forward Euler), from 0 at reset.
    """

    name = "survey-lqr"

    def __init__(self, k_roll: np.ndarray, k_pitch: np.ndarray, ts: float,
                 supply_voltage: tuple[float, float]) -> None:
        self.k = (np.asarray(k_roll, float).reshape(4), np.asarray(k_pitch, float).reshape(4))
        self.ts = ts
        self.supply = supply_voltage
        self._states = [tuple(STATE_NAMES.index(n) for n in (ax.angle, ax.rate, ax.wheel_speed))
                        for ax in (ROLL, PITCH)]
        self.reset()

    def reset(self) -> None:
        """Wheel angles back to 0."""
        self.wheel_angle = np.zeros(2)

    def __call__(self, x_est: np.ndarray) -> np.ndarray:
        out = np.zeros(2)
        for i, (angle_at, rate_at, speed_at) in enumerate(self._states):
            speed = x_est[speed_at]
            z = np.array([x_est[angle_at], x_est[rate_at], self.wheel_angle[i], speed])
            volts = -float(self.k[i] @ z)
            out[i] = np.clip(volts / self.supply[i], -1.0, 1.0)
            self.wheel_angle[i] += self.ts * speed
        return out


def make_controller(name: str, params: Params, *,
                    pid: tuple[PidGains, PidGains] = (SURVEY_ROLL_PID, SURVEY_PITCH_PID),
                    weights: SurveyWeights = SURVEY_WEIGHTS,
                    designs: DesignCache | None = DESIGNS) -> Controller:
    """A controller by name: the one place controllers are built.

    Parameters
    ----------
    name
        ``"lqr"``: the paper's DLQR (gain per ``params.lqr.gain_source``); ``"pid"``: the
        survey's PIDs; ``"survey-lqr"``: the survey's LQR designed on the model
        ``params.lqr.gain_source`` names ('printed' falls back to the paper model).
    params
        The parameters (control period, supply voltages, LQR settings).
    pid
        Roll and pitch PID gains of ``"pid"`` (default: the survey's, eqs. 20–21).
    weights
        Weights of ``"survey-lqr"`` (default: the survey's).
    designs
        Where the ``"lqr"`` gain is kept between runs; None designs it afresh.
    """
    if name == "lqr":
        return StateFeedback(lqr_gain(params, designs))
    ts = params.timing.control_dt
    supply = (params.motor_rw.supply_voltage, params.motor_wheel.supply_voltage)
    model = design_model(params)
    if name == "pid":
        signs = (restoring_sign(model.b(ROLL.rate, ROLL.input)),
                 restoring_sign(model.b(PITCH.rate, PITCH.input)))
        return SurveyPid(ts, supply, signs, roll=pid[0], pitch=pid[1])
    if name == "survey-lqr":
        gains = []
        for ax, v, q, r in ((ROLL, supply[0], weights.q_roll, weights.r_roll),
                            (PITCH, supply[1], weights.q_pitch, weights.r_pitch)):
            a3, b3 = model.axis(ax.name)
            gains.append(axis_lqr_gain(a3, b3, v, ts, np.diag(q), np.array([[r]])))
        return SurveyLqr(gains[0], gains[1], ts, supply)
    raise ValueError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {name!r}")

