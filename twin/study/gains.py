"""Controller gains a study can vary: the survey's PID gains and LQR weights (Vu et al.).

The twin's ``pid`` and ``survey-lqr`` controllers (:mod:`twin.controllers`) use the
survey's printed numbers as constants; a study sweeps them by these dotted names, which
are study settings (not :class:`~twin.params.Params` fields):

==================  =========  =====================================================
name                default    meaning (survey equation)
==================  =========  =====================================================
pid.roll_kp         120        roll Kp [V/rad] (eq. 20)
pid.roll_ki         400        roll Ki [V/(rad s)] (eq. 20)
pid.roll_kd         10         roll Kd [V s/rad] (eq. 20)
pid.pitch_kp        300        pitch Kp [V/rad] (eq. 21)
pid.pitch_ki        700        pitch Ki [V/(rad s)] (eq. 21)
pid.pitch_kd        30         pitch Kd [V s/rad] (eq. 21)
survey_lqr.q1..q4   350 10     roll weights on θ, θ̇, θ_D, θ̇_D (eq. 29-30): body
                    100 10     angle, rate, reaction-wheel angle, wheel rate
survey_lqr.q5..q8   100 10     pitch weights in the survey's order ψ_w, ψ̇_w, ψ, ψ̇
                    350 10     (eq. 34, 40): wheel angle, wheel rate, body angle, rate
survey_lqr.r1, r2   1, 1       roll and pitch input weights on volts (eq. 30, 41)
==================  =========  =====================================================

The pitch defaults follow the twin's ``survey-lqr`` controller, which weighs the body
angle with 350 on both axes. Read literally in the survey's pitch order (eq. 34), eq. 41
would put 350 on the wheel angle ψ_w (Q5) and 100 on the body angle (Q7); a study can
run that reading as a case (``examples/studies/survey_q.toml``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from twin.controllers import (
    SURVEY_PITCH_PID,
    SURVEY_ROLL_PID,
    PidGains,
    SurveyLqr,
    SurveyPid,
    axis_lqr_gain,
    restoring_sign,
)
from twin.params import Params

GAINS: dict[str, float] = {
    "pid.roll_kp": SURVEY_ROLL_PID.kp, "pid.roll_ki": SURVEY_ROLL_PID.ki,
    "pid.roll_kd": SURVEY_ROLL_PID.kd, "pid.pitch_kp": SURVEY_PITCH_PID.kp,
    "pid.pitch_ki": SURVEY_PITCH_PID.ki, "pid.pitch_kd": SURVEY_PITCH_PID.kd,
    "survey_lqr.q1": 350.0, "survey_lqr.q2": 10.0, "survey_lqr.q3": 100.0,
    "survey_lqr.q4": 10.0, "survey_lqr.q5": 100.0, "survey_lqr.q6": 10.0,
    "survey_lqr.q7": 350.0, "survey_lqr.q8": 10.0, "survey_lqr.r1": 1.0,
    "survey_lqr.r2": 1.0,
}
"""Every gain name and its default (module table)."""

ROLL = slice(0, 3)
PITCH = slice(3, 6)


def check_gain(name: str, value: float) -> None:
    """Raise ValueError unless ``value`` is allowed for gain ``name``."""
    if name.startswith("pid.") and value < 0:
        raise ValueError(f"{name}: must be >= 0, got {value!r}")
    if name.startswith("survey_lqr.q") and value < 0:
        raise ValueError(f"{name}: must be >= 0 (Q positive semi-definite), got {value!r}")
    if name.startswith("survey_lqr.r") and value <= 0:
        raise ValueError(f"{name}: must be > 0 (R positive definite), got {value!r}")


def _axis_gain(a3: np.ndarray, b3_duty: np.ndarray, supply: float, ts: float,
               q: np.ndarray, r: float) -> np.ndarray:
    """:func:`twin.controllers.axis_lqr_gain` with the diagonal of Q and the scalar R."""
    return axis_lqr_gain(a3, b3_duty, supply, ts, np.diag(q), np.array([[r]]))


def build_controller(name: str, params: Params, gains: Mapping[str, float]
                     ) -> str | Callable[[np.ndarray], np.ndarray]:
    """The controller for ``name`` with ``gains`` (names of :data:`GAINS`) applied.

    With no gains for the named controller, returns ``name`` itself so the loop builds
    its own (:func:`twin.controllers.make_controller`); otherwise the same design as
    that function with the study's numbers.
    """
    from twin.model import derived_model, paper_model

    g = {**GAINS, **gains}
    ts = params.timing.control_dt
    supply = (params.motor_rw.supply_voltage, params.motor_wheel.supply_voltage)
    model = derived_model(params) if params.lqr.gain_source == "derived" else paper_model()
    if name == "pid" and any(k.startswith("pid.") for k in gains):
        signs = (restoring_sign(model.B[2, 0]), restoring_sign(model.B[5, 1]))
        roll = PidGains(g["pid.roll_kp"], g["pid.roll_ki"], g["pid.roll_kd"])
        pitch = PidGains(g["pid.pitch_kp"], g["pid.pitch_ki"], g["pid.pitch_kd"])
        return SurveyPid(ts, supply, signs, roll=roll, pitch=pitch)
    if name == "survey-lqr" and any(k.startswith("survey_lqr.") for k in gains):
        q_roll = np.array([g[f"survey_lqr.q{i}"] for i in (1, 2, 3, 4)])
        # survey pitch order (ψw, ψ̇w, ψ, ψ̇) -> the controller's (angle, rate, wheel
        # angle, wheel rate)
        q5, q6, q7, q8 = (g[f"survey_lqr.q{i}"] for i in (5, 6, 7, 8))
        q_pitch = np.array([q7, q8, q5, q6])
        k_r = _axis_gain(model.A[ROLL, ROLL], model.B[ROLL, 0:1], supply[0], ts, q_roll,
                         g["survey_lqr.r1"])
        k_p = _axis_gain(model.A[PITCH, PITCH], model.B[PITCH, 1:2], supply[1], ts, q_pitch,
                         g["survey_lqr.r2"])
        return SurveyLqr(k_r, k_p, ts, supply)
    return name
