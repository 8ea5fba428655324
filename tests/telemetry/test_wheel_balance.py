"""The wheel balance's fit of B_w on a real simulated firmware log (PyBullet closed loop,
GY-86 model, printed and decoded through its column map).

Expected values: the true B_w is the drawn robot's (``FirmwareRun.robot``); the
populations' figures (error RMS 1.4-3.4 %, coverage 65-93 % by set of runs) come from
``python -m telemetry.wheel_balance_coverage``. One log cannot measure a rate, so the
bounds here are loose but fail if the method breaks: the estimate within 10 % of the
truth (the worst logs are off by ~12 %), the push's window left out, a shorter log
refused with one clear message, and eq. 1 itself holding on the run's true state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from telemetry import wheel_balance, wheel_balance_coverage
from telemetry.replay.firmware_example import field_log, logged_params


@pytest.fixture(scope="module")
def changed_log():
    return field_log("changed", 12.0, 1)


def test_changed_robot_friction_found_within_its_interval(changed_log):
    log, fw = changed_log
    truth = fw.robot["motor_wheel.viscous_friction"]
    fit = wheel_balance.fit_wheel_friction(log, logged_params())
    assert abs(fit.friction / truth - 1.0) < 0.10
    lo, hi = fit.interval()
    assert lo <= truth <= hi
    # the nominal friction (Table I, 0.1) is what a changed robot must be told from
    assert fit.interval()[0] > logged_params().motor_wheel.viscous_friction
    assert 0.0 < fit.friction_se < 0.05 * truth
    # residuals at the encoder's rounding (one count / sqrt 12), not above twice it
    count = 2 * math.pi / logged_params().replace(log.sensors).encoders.wheel_counts_per_rev
    assert fit.residual_rms < 2 * count / math.sqrt(12)


def test_push_window_is_left_out(changed_log):
    log, fw = changed_log
    from telemetry.replay.api import prepare

    prep = prepare(log, logged_params(), "plant")
    data = wheel_balance.wheel_data(prep.rows, prep.params,
                                    float(prep.rebuilt.calibration.gyro_offset[1]))
    all_windows = wheel_balance.windows(data, 1.0)
    fit = wheel_balance.fit_data(data, 1.0)
    assert fit.rejected >= 1 and fit.windows + fit.rejected == len(all_windows)
    # without screening, the push's window stays in and the fit is worse
    kept = wheel_balance.fit_data(data, 1.0, reject=False)
    assert kept.rejected == 0 and kept.windows == len(all_windows)
    t = (prep.rows["t_us"] - prep.rows["t_us"][0]) * 1e-6
    push = [w for w in all_windows if t[w[0]] <= fw.push_t_s < t[w[1] - 1]]
    assert len(push) == 1
    # at the true friction (body at Table I) the push's window stands out
    x = wheel_balance.parameters(prep.params.replace(
        {"motor_wheel.viscous_friction": fw.robot["motor_wheel.viscous_friction"]}))
    rms = [float(np.sqrt(np.mean(r ** 2)))
           for r in wheel_balance.window_residuals(x, data, all_windows)]
    i = all_windows.index(push[0])
    assert rms[i] > wheel_balance.REJECT_MEDIAN_RMS * np.median(rms)


def test_short_log_is_refused_with_one_line():
    log, _ = field_log("nominal", 3.0, 2)
    with pytest.raises(wheel_balance.WheelBalanceError, match="usable windows"):
        wheel_balance.fit_wheel_friction(log, logged_params())


def test_coverage_script_rejects_bad_options(capsys):
    assert wheel_balance_coverage.main(["-n", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "must be positive" in err[0]


def test_pitch_plane_balance_holds_on_the_true_state(changed_log):
    """Eq. 1 on the run's true state and its logged mean motor torque per period: away
    from the push (an external force, which eq. 1 leaves out) the momentum change matches
    the torque impulse to 1 % of the impulses' spread, roll, yaw and rim included
    (measured: ~0.1 %); within the push it does not."""
    from twin.params import Params

    _, fw = changed_log
    rows = fw.rows
    rb = Params().replace(fw.robot).robot
    a = rb.wheel_inertia + rb.total_mass * rb.wheel_radius ** 2
    r_beta = rb.wheel_radius * (rb.body_mass * rb.body_com_height + rb.rw_mass * rb.rw_height)
    momentum = a * rows["true_wheel_speed"] + r_beta * np.cos(rows["true_pitch"]) * rows[
        "true_pitch_rate"]
    impulse = rows["torque_wheel"][:-1] * Params().timing.control_dt
    residual = impulse - np.diff(momentum)
    t = np.arange(len(impulse)) * Params().timing.control_dt
    quiet = np.abs(t - fw.push_t_s) > 0.5
    assert np.std(residual[quiet]) < 0.01 * np.std(impulse[quiet])
    assert np.abs(np.sum(residual[~quiet])) > 10 * np.abs(np.sum(residual[quiet]))


def test_backlash_gearbox_is_refused(changed_log):
    log, _ = changed_log
    params = logged_params().replace({"actuation.backlash_wheel_deg": 1.0})
    with pytest.raises(wheel_balance.WheelBalanceError, match="rigid travel-wheel gearbox"):
        wheel_balance.fit_wheel_friction(log, params)
