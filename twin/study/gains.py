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

from collections.abc import Mapping
from typing import Any

from twin.controllers import (
    SURVEY_PITCH_PID,
    SURVEY_ROLL_PID,
    SURVEY_WEIGHTS,
    PidGains,
    SurveyWeights,
)

_W = SURVEY_WEIGHTS
GAINS: dict[str, float] = {
    "pid.roll_kp": SURVEY_ROLL_PID.kp, "pid.roll_ki": SURVEY_ROLL_PID.ki,
    "pid.roll_kd": SURVEY_ROLL_PID.kd, "pid.pitch_kp": SURVEY_PITCH_PID.kp,
    "pid.pitch_ki": SURVEY_PITCH_PID.ki, "pid.pitch_kd": SURVEY_PITCH_PID.kd,
    # roll in the controller's order; pitch in the survey's (wheel angle, wheel rate,
    # angle, rate), i.e. the controller's entries 3, 4, 1, 2
    **{f"survey_lqr.q{i + 1}": q for i, q in enumerate(_W.q_roll)},
    **{f"survey_lqr.q{i + 5}": _W.q_pitch[j] for i, j in enumerate((2, 3, 0, 1))},
    "survey_lqr.r1": _W.r_roll, "survey_lqr.r2": _W.r_pitch,
}
"""Every gain name and its default (module table)."""


def check_gain(name: str, value: float) -> None:
    """Raise ValueError unless ``value`` is allowed for gain ``name``."""
    if name.startswith("pid.") and value < 0:
        raise ValueError(f"{name}: must be >= 0, got {value!r}")
    if name.startswith("survey_lqr.q") and value < 0:
        raise ValueError(f"{name}: must be >= 0 (Q positive semi-definite), got {value!r}")
    if name.startswith("survey_lqr.r") and value <= 0:
        raise ValueError(f"{name}: must be > 0 (R positive definite), got {value!r}")


def controller_options(gains: Mapping[str, float]) -> dict[str, Any]:
    """The :func:`twin.controllers.make_controller` keywords for ``gains`` (names of
    :data:`GAINS`; the ones not given keep their defaults).

    Returns ``pid`` (roll and pitch :class:`~twin.controllers.PidGains`) and ``weights``
    (:class:`~twin.controllers.SurveyWeights`): the pitch weights are given in the
    survey's pitch order (ψw, ψ̇w, ψ, ψ̇) and passed in the controller's (angle, rate,
    wheel angle, wheel rate).
    """
    g = {**GAINS, **gains}
    pid = (PidGains(g["pid.roll_kp"], g["pid.roll_ki"], g["pid.roll_kd"]),
           PidGains(g["pid.pitch_kp"], g["pid.pitch_ki"], g["pid.pitch_kd"]))
    q1, q2, q3, q4, q5, q6, q7, q8 = (g[f"survey_lqr.q{i}"] for i in range(1, 9))
    weights = SurveyWeights(q_roll=(q1, q2, q3, q4), q_pitch=(q7, q8, q5, q6),
                            r_roll=g["survey_lqr.r1"], r_pitch=g["survey_lqr.r2"])
    return {"pid": pid, "weights": weights}
