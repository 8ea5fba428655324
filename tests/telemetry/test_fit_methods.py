"""``telemetry fit --method``: the reaction wheel's momentum balance inside the fit.

Expected values come from the simulated logs' known robots: the firmware-style logs of
telemetry.replay.firmware_example (a robot drawn within the build spread, "changed": a
10-20 % heavier reaction wheel and 30-60 % more wheel friction; ``FirmwareRun.robot``
holds its true values), and twin runs with injected parameters. The 2 % bound on J_r is
the balance's own accuracy on such logs (0.83 % RMS over 30 nominal logs,
tests/telemetry/test_momentum.py checks 2 % per log); the balance's standard errors are
its sensor-model bootstrap (telemetry/momentum.py).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from telemetry import fit_stats
from telemetry.cli import main
from telemetry.fit import BALANCE_FREE, DEFAULT_FREE, FitError, fit
from telemetry.replay import from_table
from telemetry.replay.firmware_example import field_log, logged_params
from twin.loop import simulate
from twin.params import Params
from twin.runlog import write_csv

NOMINAL = Params()
TRUTH = {"robot.rw_inertia": 0.013472 * 1.15, "motor_rw.viscous_friction": 0.12}


@pytest.fixture(scope="module")
def perturbed_rows() -> np.ndarray:
    return simulate(NOMINAL.replace(TRUTH), seconds=4.0).rows


@pytest.fixture(scope="module")
def changed():
    """A changed robot's 12 s firmware log, fitted with the default method and free set."""
    log, run = field_log("changed", 12.0, 0)
    return fit(log, logged_params(), windows=30), run.robot


def test_auto_takes_the_wheel_from_the_balance_within_2_percent(changed):
    result, robot = changed
    assert result.method == "auto"
    assert [e.name for e in result.estimates] == list(DEFAULT_FREE)
    methods = {e.name: e.method for e in result.estimates}
    assert methods == {"robot.rw_inertia": "balance", "motor_rw.viscous_friction": "balance",
                       "motor_wheel.viscous_friction": "prediction"}
    j_r = result.estimate("robot.rw_inertia")
    truth = robot["robot.rw_inertia"]
    assert truth > 1.05 * j_r.nominal  # the change is there to be seen
    assert j_r.ci95[0] <= truth <= j_r.ci95[1], (j_r, truth)
    assert abs(j_r.value / truth - 1.0) < 0.02
    # the balance's interval is the normal one on its bootstrap standard error
    assert j_r.ci95[1] - j_r.value == pytest.approx(1.959964 * j_r.stderr)
    assert math.isnan(j_r.stderr_windows) and j_r.window_sets == ()
    # the fitted robot carries the balance's values, J_br following J_r
    p = result.params
    assert p.robot.rw_inertia == j_r.value
    assert p.motor_rw.viscous_friction == result.estimate("motor_rw.viscous_friction").value
    assert p.robot.body_pitch_inertia == pytest.approx(logged_params().robot.body_pitch_inertia)
    assert any("from the reaction wheel's momentum balance; motor_wheel.viscous_friction "
               "from the prediction fit" in n for n in result.notes)


def test_auto_carries_the_balance_uncertainty_into_the_prediction_fit(changed):
    result, _ = changed
    b = result.balance
    assert b is not None and b["names"] == list(BALANCE_FREE)
    cov = np.array(b["covariance"])
    corr = np.array(result.correlation)
    # J_r and B_vr: the balance's own correlation
    assert corr[0, 1] == pytest.approx(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1]))
    assert np.allclose(corr, corr.T) and np.all(np.abs(corr) <= 1.0)
    assert np.all(np.linalg.eigvalsh(corr) > -1e-9)  # a valid joint covariance
    assert set(result.condition_numbers) == {"balance", "prediction"}
    wheel = result.estimate("motor_wheel.viscous_friction")
    assert wheel.stderr_held > 0
    assert any("momentum balance's standard errors of robot.rw_inertia" in n
               for n in result.notes)


def test_balance_refuses_a_parameter_it_does_not_fit(perturbed_rows):
    with pytest.raises(FitError, match=r"method balance fits only robot\.rw_inertia and "
                       r"motor_rw\.viscous_friction .*not motor_wheel\.viscous_friction"):
        fit(from_table(perturbed_rows), NOMINAL, ["robot.rw_inertia",
                                                  "motor_wheel.viscous_friction"],
            method="balance")
    with pytest.raises(FitError, match="method 'fast': not one of auto, balance, prediction"):
        fit(from_table(perturbed_rows), NOMINAL, method="fast")


def test_balance_alone_runs_no_prediction_fit(perturbed_rows):
    r = fit(from_table(perturbed_rows), NOMINAL, method="balance")  # its two by default
    assert [e.name for e in r.estimates] == list(BALANCE_FREE)
    assert r.evaluations == 0 and math.isnan(r.cost)
    for e in r.estimates:
        assert e.method == "balance"
        assert e.ci95[0] <= TRUTH[e.name] <= e.ci95[1], e


def test_auto_with_backlash_falls_back_with_a_warning(perturbed_rows):
    backlash = NOMINAL.replace({"actuation.backlash_rw_deg": 0.5})
    r = fit(from_table(perturbed_rows), backlash, ["robot.rw_inertia"], windows=6)
    assert r.estimate("robot.rw_inertia").method == "prediction"
    assert r.balance is None
    warning = next(w for w in r.warnings if w.startswith("momentum balance not used"))
    assert "rigid gearbox" in warning and "from the prediction fit instead" in warning
    assert any(n == f"WARNING {warning}" for n in r.notes)
    # asked for explicitly, the balance refuses the log instead
    with pytest.raises(FitError, match="rigid gearbox"):
        fit(from_table(perturbed_rows), backlash, method="balance")


def test_json_says_which_method_gave_each_parameter(perturbed_rows, tmp_path, capsys):
    log = tmp_path / "log.csv"
    write_csv(perturbed_rows, log)
    for method, expected in (("auto", "balance"), ("prediction", "prediction")):
        assert main(["fit", str(log), "--free", "robot.rw_inertia", "--windows", "6",
                     "--method", method, "--out", str(tmp_path / "f.toml"), "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["method"] == method
        est = doc["params"]["robot.rw_inertia"]
        assert est["method"] == expected
        assert est["ci95"][0] <= TRUTH["robot.rw_inertia"] <= est["ci95"][1]
        if expected == "balance":  # no sandwich, no jackknife: null, not NaN
            assert est["stderr_windows"] is None and est["window_sets"] == []
            assert doc["cost"] is None and doc["balance"]["windows"] >= 3
    assert "(nominal 0.013472; balance)" in _text_line(tmp_path, capsys)


def _text_line(tmp_path, capsys) -> str:
    log = tmp_path / "log.csv"
    assert main(["fit", str(log), "--free", "robot.rw_inertia", "--no-progress",
                 "--out", str(tmp_path / "f.toml")]) == 0
    return capsys.readouterr().out


def test_a_held_parameter_can_carry_an_absolute_standard_error(perturbed_rows):
    """``held_stderr``: the consider covariance of a held parameter known to ± σ (its
    unit) grows linearly with σ; with no build tolerance it is the only held part."""
    def held_part(se: float) -> float:
        r = fit(from_table(perturbed_rows), NOMINAL, ["motor_rw.viscous_friction"],
                method="prediction", windows=6, held_tolerance={},
                held_stderr={"robot.rw_inertia": se})
        return r.estimate("motor_rw.viscous_friction").stderr_held

    assert held_part(0.0) == 0.0
    one, two = held_part(1e-4), held_part(2e-4)
    assert one > 0 and two == pytest.approx(2.0 * one, rel=1e-9)
    with pytest.raises(FitError, match="free, so it cannot also be held"):
        fit(from_table(perturbed_rows), NOMINAL, ["robot.rw_inertia"],
            held_stderr={"robot.rw_inertia": 1e-4})


def test_consider_covariance_with_a_full_covariance_matches_independent_spreads():
    rng = np.random.default_rng(0)
    jac, jac_held = rng.normal(size=(50, 2)), rng.normal(size=(50, 3))
    sd = np.array([0.1, 0.2, 0.3])
    diag = fit_stats.consider_covariance(jac, jac_held, np.diag(sd**2))
    assert np.allclose(diag, fit_stats.consider_covariance(jac, jac_held, sd))
    # perfectly correlated held parameters add their effects before squaring
    full = np.outer(sd, sd)
    sens = fit_stats.consider_sensitivity(jac, jac_held) @ sd
    assert np.allclose(fit_stats.consider_covariance(jac, jac_held, full), np.outer(sens, sens))


def test_a_level_calibration_error_does_not_move_the_wheel_friction():
    """The smoothed pitch sits on the level calibration, which nothing in the readings
    can check (telemetry.fit.REFERENCE_LEVEL): a calibration 0.1° off in pitch must
    not move the fitted wheel friction (before the level was fitted it moved it by 22 %
    on this log), and the note's fitted level moves by the 0.1°."""
    from telemetry.fit import REFERENCE_LEVEL
    from telemetry.replay.calibration import Calibration
    from telemetry.replay.firmware_example import firmware_table

    _, run = field_log("nominal", 12.0, 0, schema="run-log")
    level, gyro = run.calibration
    shift = math.radians(0.1)
    results = [fit(from_table(firmware_table(run),
                              calibration=Calibration(level + np.array([0.0, d]), gyro)),
                   logged_params(), windows=30) for d in (0.0, shift)]
    assert [e.name for e in results[1].estimates] == list(DEFAULT_FREE)
    wheel = [r.estimate("motor_wheel.viscous_friction") for r in results]
    assert wheel[1].value == pytest.approx(wheel[0].value, rel=0.01)
    levels = []
    for r in results:
        note = next(n for n in r.notes if f"(not reported, {REFERENCE_LEVEL})" in n)
        levels.append(float(note.split("): ")[1].split(" deg")[0]))
    # a calibration that reads the level higher leaves the smoothed pitch lower
    assert levels[1] - levels[0] == pytest.approx(-0.1, abs=0.01)
