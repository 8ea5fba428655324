"""The reaction wheel's momentum balance (telemetry/momentum.py) on simulated firmware logs.

The logs come from telemetry.replay.firmware_example: the twin's sensed closed loop on a
robot drawn within the build spread (and, for "changed", a 10-20 % heavier reaction
wheel), printed as a firmware would (1000-count encoders, raw gyro counts, PWM steps,
battery with ADC noise, lost rows). The robot's true J_r and B_vr are known from the
draw, so the fit is checked against them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from telemetry.momentum import (
    WINDOW_S,
    BalanceError,
    _between_rows,
    _bootstrap_cov,
    _residuals,
    _supply_cov,
    _window_inputs,
    fit_wheel,
    roll_rate,
)
from telemetry.replay.api import prepare
from telemetry.replay.firmware_example import field_log, logged_params
from twin.motor import Actuator


def _prepared(kind: str, run: int, seconds: float = 12.0):
    log, fw_run = field_log(kind, seconds, run)
    prep = prepare(log, logged_params(), "plant")
    rate, source = roll_rate(prep.rows, prep.params, prep.rebuilt.calibration)
    assert source == "the gyro (less its offset)"
    return prep, rate, fw_run.robot


@pytest.fixture(scope="module")
def changed():
    return _prepared("changed", 0)


def test_recovers_a_heavier_wheel_within_its_interval(changed):
    prep, rate, robot = changed
    fit = fit_wheel(prep.rows, prep.params, rate)
    true_j = robot["robot.rw_inertia"]
    true_b = robot["motor_rw.viscous_friction"]
    # the drawn wheel is 10-20 % heavier than Table I's: the fit must see that
    assert fit.inertia_ratio > 1.05
    lo, hi = fit.ci95("inertia")
    assert lo <= true_j <= hi
    assert abs(fit.inertia / true_j - 1.0) < 0.02
    lo, hi = fit.ci95("friction")
    assert lo <= true_b <= hi
    # the encoder's quantization is all that is left when the model is the twin's
    assert fit.residual_rms < 1.15 * fit.quantization_rms


def test_same_seed_same_result_and_the_interval_is_not_degenerate(changed):
    prep, rate, _ = changed
    a = fit_wheel(prep.rows, prep.params, rate, draws=50)
    b = fit_wheel(prep.rows, prep.params, rate, draws=50)
    assert a.inertia == b.inertia and np.array_equal(a.cov, b.cov)
    # quantization of 1000-count encoders over ~10 windows: a few tenths of a percent
    assert 0.001 < a.inertia_stderr / a.inertia < 0.05


def _balance_point(prep, rate):
    """The windows' data of ``prep``'s log and the Table I point (ln J_r, ln b)."""
    params = prep.params
    inp, _ = _window_inputs(prep.rows, params, rate, np.ones(len(prep.rows), dtype=bool),
                            WINDOW_S)
    law = Actuator(params).laws[0]
    x = np.log([params.robot.rw_inertia,
                law.gain * law.emf + params.motor_rw.viscous_friction])
    return inp, x, np.random.default_rng(7).normal(size=(2, inp.angle.size))


def test_the_bootstrap_is_each_draw_through_the_residuals(changed):
    """The bootstrap maps a draw to its residuals by two (L, L) matrices read off
    _residuals; the same draws (the same generator stream), each integrated by
    _residuals at the physics step, give the same covariance up to rounding."""
    prep, rate, _ = changed
    params = prep.params
    inp, x, step = _balance_point(prep, rate)
    draws, seed = 30, 4
    q = 2.0 * math.pi / params.encoders.rw_counts_per_rev
    sigma = params.imu.gyro_noise_sigma
    assert sigma > 0
    fitted = inp.angle - _residuals(x, inp.angle, inp.gyro, inp.drive, inp.gyro_fine,
                                    inp).reshape(inp.angle.shape)
    rng = np.random.default_rng(seed)
    shifts = []
    for _ in range(draws):
        quantized = np.floor(fitted / q + rng.uniform(0.0, 1.0, (len(fitted), 1))) * q - fitted
        noise = rng.normal(0.0, sigma, fitted.shape)
        shifts.append(step @ _residuals(x, quantized, noise, np.zeros_like(inp.drive),
                                        _between_rows(noise, inp.substeps), inp))
    np.testing.assert_allclose(_bootstrap_cov(x, inp, params, step, draws, seed),
                               np.cov(shifts, rowvar=False), rtol=1e-9)


def test_the_supply_draws_are_each_integrated_through_the_residuals(changed):
    """The supply noise's draws go through one matrix read off _residuals; the same
    draws integrated by _residuals at the physics step give the same covariance up to
    rounding."""
    prep, rate, _ = changed
    inp, x, step = _balance_point(prep, rate)
    assert inp.supply_noise > 0  # the firmware log's battery reading is noisy
    draws, seed = 30, 4
    w, length = inp.angle.shape
    volts = np.random.default_rng([seed, 1]).normal(0.0, inp.supply_noise,
                                                    (draws, w, length - 1))
    shifts = []
    for v in volts:
        drive = np.repeat(v, inp.substeps, axis=1) * inp.drive_per_volt
        zero = np.zeros_like(inp.angle)
        shifts.append(step @ _residuals(x, zero, zero, drive, np.zeros_like(drive), inp))
    np.testing.assert_allclose(_supply_cov(x, inp, step, draws, seed),
                               np.cov(shifts, rowvar=False), rtol=1e-9)


def test_a_wrong_gyro_scale_moves_the_estimate_by_little(changed):
    """The body's rate enters only through the wheel's absolute speed; a gyro 3 % off
    (the datasheet's tolerance) moves J_r by far less than the wheel's change."""
    prep, rate, _ = changed
    a = fit_wheel(prep.rows, prep.params, rate, draws=20)
    b = fit_wheel(prep.rows, prep.params, rate * 1.03, draws=20)
    assert abs(b.inertia / a.inertia - 1.0) < 0.005


def test_refuses_backlash_and_short_logs(changed):
    prep, rate, _ = changed
    with pytest.raises(BalanceError, match="rigid gearbox"):
        fit_wheel(prep.rows, prep.params.replace({"actuation.backlash_rw_deg": 1.0}), rate)
    with pytest.raises(BalanceError, match="usable windows"):
        fit_wheel(prep.rows[:120], prep.params, rate[:120])  # 1.2 s: two windows
    usable = np.zeros(len(prep.rows), dtype=bool)
    with pytest.raises(BalanceError, match="only 0 usable windows"):
        fit_wheel(prep.rows, prep.params, rate, usable=usable)


def test_nominal_robot_is_within_build_spread():
    prep, rate, robot = _prepared("nominal", 1)
    fit = fit_wheel(prep.rows, prep.params, rate)
    # as built: J_r within ±3 % of Table I (firmware_example.BUILD_SPREAD)
    assert abs(fit.inertia_ratio - 1.0) < 0.035
    assert math.isclose(fit.inertia, robot["robot.rw_inertia"], rel_tol=0.02)


def test_supply_reading_noise_is_recovered_from_the_log():
    # firmware_example prints the battery with BATTERY_ADC_NOISE_MV of white ADC noise
    # (then rounds to 1 mV); the estimate must find it, not the battery's slow change.
    from telemetry.momentum import supply_reading_noise
    from telemetry.replay.firmware_example import BATTERY_ADC_NOISE_MV

    rng = np.random.default_rng(5)
    sagging = np.linspace(12.3, 11.9, 3000)  # a battery running down over 30 s
    reading = np.round(sagging + rng.normal(0.0, BATTERY_ADC_NOISE_MV * 1e-3, 3000), 3)
    assert supply_reading_noise(reading) == pytest.approx(BATTERY_ADC_NOISE_MV * 1e-3,
                                                          rel=0.1)
    assert supply_reading_noise(sagging) < 1e-6


def test_a_noisier_supply_reading_widens_the_interval(changed):
    # The drive is computed from the logged voltage, so its noise is part of the error.
    prep, rate, _ = changed
    quiet = prep.rows.copy()
    quiet["battery_v"] = np.mean(quiet["battery_v"])
    noisy = prep.rows.copy()
    noisy["battery_v"] = noisy["battery_v"] + np.random.default_rng(2).normal(
        0.0, 0.2, len(noisy))
    se_quiet = fit_wheel(quiet, prep.params, rate, draws=50).inertia_stderr
    se_noisy = fit_wheel(noisy, prep.params, rate, draws=50).inertia_stderr
    assert se_noisy > 1.5 * se_quiet


def test_a_gyro_zero_rate_offset_costs_nothing(changed):
    # A nuisance parameter: a biased gyro must not bias the inertia. A
    # constant offset in the roll rate is a constant in the total speed s, whose decay
    # the window's free start speed already spans (module docstring), so 2 deg/s (four
    # times the GY-86 model's residual bias) moves neither estimate.
    prep, rate, _ = changed
    clean = fit_wheel(prep.rows, prep.params, rate, draws=20)
    biased = fit_wheel(prep.rows, prep.params, rate + math.radians(2.0), draws=20)
    assert abs(biased.inertia - clean.inertia) < 1e-6 * clean.inertia_stderr
    assert abs(biased.friction - clean.friction) < 1e-6 * clean.friction_stderr
