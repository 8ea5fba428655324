"""Figures of one run for a study table: did it balance, how well, at what cost.

All figures come from the run log (one row per control step, Ts = ``timing.control_dt``)
and use the *true* state, so they judge the robot, not its estimator. Angles are in
degrees, times in seconds, torques in N m, speeds in rad/s, energy in J. A figure that a
run cannot have (time to fall of a balanced run, settling time of a fallen one) is NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twin.metrics import estimator_rms_deg, settling_time
from twin.params import Params

SATURATION_FRACTION = 0.999
"""A step is saturated when |duty| ≥ 0.999 (the PWM limit is 1) or the step's mean motor
torque reaches 0.999 × ``max_torque`` (the gearbox limit of :mod:`twin.motor`)."""

STEADY_AFTER_S = 1.0
"""The ``*_after_1s`` figures use the steps at t ≥ 1 s: the paper's ±5° start has been
recovered by then (it settles in about 0.5 s), so what is left is the loop's own residual
motion, e.g. a limit cycle."""

METRICS: dict[str, str] = {
    "balanced": "1 if the run lasted its full time without falling, else 0",
    "time_to_fall_s": "time of the first step beyond run.fall_angle_deg [s]; NaN if balanced",
    "settling_roll_s": "2 % settling time of roll [s] (twin.metrics.settling_time); NaN "
                       "if fell or never settled",
    "settling_pitch_s": "2 % settling time of pitch [s]; NaN if fell or never settled",
    "disturbance_settling_roll_s": "2 % settling time of roll after a disturbance, from "
                                   "the disturbance's start [s], the longest over the "
                                   "scenario's impulses (disturbance_settling_times); NaN "
                                   "without impulses, if fell, or if one never settled",
    "disturbance_settling_pitch_s": "the same for pitch [s]",
    "rms_roll_deg": "RMS roll over the run [deg]",
    "rms_pitch_deg": "RMS pitch over the run [deg]",
    "rms_roll_after_1s_deg": "RMS roll over t >= 1 s [deg]; NaN if fell or shorter",
    "rms_pitch_after_1s_deg": "RMS pitch over t >= 1 s [deg]; NaN if fell or shorter",
    "peak_roll_deg": "max |roll| [deg]",
    "peak_pitch_deg": "max |pitch| [deg]",
    "final_roll_deg": "|roll| at the last step [deg]",
    "final_pitch_deg": "|pitch| at the last step [deg]",
    "peak_torque_rw_nm": "max |step-mean reaction wheel torque| [N m]",
    "peak_torque_wheel_nm": "max |step-mean travel wheel torque| [N m]",
    "peak_duty_rw": "max |reaction wheel duty| [-]",
    "peak_duty_wheel": "max |travel wheel duty| [-]",
    "saturation_rw_s": "time the reaction wheel motor is saturated [s]",
    "saturation_wheel_s": "time the travel wheel motor is saturated [s]",
    "saturation_rw_after_1s_frac": "fraction of the steps at t >= 1 s with the reaction "
                                   "wheel motor saturated [-]; NaN if fell or shorter",
    "peak_rw_speed_rad_s": "max |reaction wheel speed| relative to the body [rad/s]",
    "energy_j": "mechanical shaft work of both motors, sum over steps of |τ ω| Ts [J]",
    "estimator_rms_roll_deg": "RMS of estimated minus true roll [deg]; NaN with "
                              "sensors = truth (no estimator)",
    "estimator_rms_pitch_deg": "RMS of estimated minus true pitch [deg]; NaN with "
                               "sensors = truth",
    "simulated_s": "simulated time of the run [s]",
}
"""Every per-run figure with its meaning and unit; the columns of the study table."""


def disturbance_settling_times(t: np.ndarray, y: np.ndarray,
                               starts: Sequence[float]) -> list[float]:
    """Settling time [s] of ``y`` after each disturbance, measured from its start.

    The window of disturbance k runs from its start ``starts[k]`` [s] to the next
    disturbance's start (or the end of the log). Within it, the settling time is
    :func:`twin.metrics.settling_time` (2 % of the window's peak |y|) minus the start:
    the time the robot needed to recover from that push, not from the release at t = 0.
    NaN for a window that holds no step or in which ``y`` never settles.
    """
    order = sorted(float(s) for s in starts)
    out = []
    for k, t0 in enumerate(order):
        t1 = order[k + 1] if k + 1 < len(order) else math.inf
        window = (t >= t0) & (t < t1)
        st = settling_time(t[window], y[window]) if np.any(window) else None
        out.append(math.nan if st is None else st - t0)
    return out


def run_metrics(rows: np.ndarray, *, fell: bool, seconds: float,
                params: Params, disturbances: Sequence[float] = ()) -> dict[str, float]:
    """The :data:`METRICS` of one run log.

    Parameters
    ----------
    rows : structured array
        The run log (:mod:`twin.runlog`), one row per control step.
    fell : bool
        Whether the run ended in a fall.
    seconds : float
        Simulated time of the run [s].
    params : Params
        The run's parameters (control period, fall angle, torque limits).
    disturbances : sequence of float
        Start times [s] of the scenario's impulses (:attr:`twin.scenario.Impulse.t`), for
        the ``disturbance_settling_*`` figures.

    Notes
    -----
    Energy is the mechanical work at the gearbox shafts, ``Σ_k (|τ_rw,k ω_rw,k| +
    |τ_w,k ω_w,k|) Ts``, with τ the step-mean motor torque and ω the joint speed at the
    step's start (rectangle rule). The absolute value counts braking as effort too, so it
    measures how hard the motors work, not the battery charge drawn (which would add the
    I²R copper loss and subtract regeneration).
    """
    nan = math.nan
    ts = params.timing.control_dt
    n = len(rows)
    out: dict[str, float] = {k: nan for k in METRICS}
    out["simulated_s"] = float(seconds)
    out["balanced"] = float(not fell and n > 0)
    if n == 0:
        return out
    t = rows["t_us"] * 1e-6
    roll = np.rad2deg(rows["true_roll"])
    pitch = np.rad2deg(rows["true_pitch"])
    limit = params.run.fall_angle_deg
    if fell:
        beyond = np.flatnonzero((np.abs(roll) > limit) | (np.abs(pitch) > limit))
        out["time_to_fall_s"] = float(t[beyond[0]]) if len(beyond) else float(t[-1])
    else:
        for axis, y in (("roll", roll), ("pitch", pitch)):
            st = settling_time(t, y)
            out[f"settling_{axis}_s"] = nan if st is None else st
            if len(disturbances):
                # the longest recovery; a NaN (never settled) is the worst of all
                after = disturbance_settling_times(t, y, disturbances)
                out[f"disturbance_settling_{axis}_s"] = (
                    nan if any(math.isnan(v) for v in after) else max(after))
    out["rms_roll_deg"] = float(np.sqrt(np.mean(roll**2)))
    out["rms_pitch_deg"] = float(np.sqrt(np.mean(pitch**2)))
    out["peak_roll_deg"] = float(np.max(np.abs(roll)))
    out["peak_pitch_deg"] = float(np.max(np.abs(pitch)))
    out["final_roll_deg"] = float(abs(roll[-1]))
    out["final_pitch_deg"] = float(abs(pitch[-1]))
    tau_rw, tau_w = rows["torque_rw"], rows["torque_wheel"]
    duty_rw, duty_w = rows["duty_rw"], rows["duty_wheel"]
    out["peak_torque_rw_nm"] = float(np.max(np.abs(tau_rw)))
    out["peak_torque_wheel_nm"] = float(np.max(np.abs(tau_w)))
    out["peak_duty_rw"] = float(np.max(np.abs(duty_rw)))
    out["peak_duty_wheel"] = float(np.max(np.abs(duty_w)))
    f = SATURATION_FRACTION
    sat_rw = (np.abs(duty_rw) >= f) | (np.abs(tau_rw) >= f * params.motor_rw.max_torque)
    sat_w = (np.abs(duty_w) >= f) | (np.abs(tau_w) >= f * params.motor_wheel.max_torque)
    out["saturation_rw_s"] = float(np.count_nonzero(sat_rw) * ts)
    out["saturation_wheel_s"] = float(np.count_nonzero(sat_w) * ts)
    steady = t >= STEADY_AFTER_S - 0.5 * ts
    if not fell and np.any(steady):
        out["rms_roll_after_1s_deg"] = float(np.sqrt(np.mean(roll[steady] ** 2)))
        out["rms_pitch_after_1s_deg"] = float(np.sqrt(np.mean(pitch[steady] ** 2)))
        out["saturation_rw_after_1s_frac"] = float(np.mean(sat_rw[steady]))
    w_rw = rows["true_rw_speed"]
    # travel wheel joint speed relative to the body: θ̇w − ψ̇ (twin.simulation.true_state)
    w_w = rows["true_wheel_speed"] - rows["true_pitch_rate"]
    out["peak_rw_speed_rad_s"] = float(np.max(np.abs(w_rw)))
    out["energy_j"] = float(np.sum(np.abs(tau_rw * w_rw) + np.abs(tau_w * w_w)) * ts)
    for axis, rms in estimator_rms_deg(rows).items():
        out[f"estimator_rms_{axis}_deg"] = nan if rms is None else rms
    return out
