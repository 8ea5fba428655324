"""``telemetry fit`` recovers injected perturbations within its stated uncertainty.

Expected values: the log is made by the twin with known perturbed parameters (+15 %
reaction wheel inertia, +20 % reaction wheel friction); the fit starts from the nominal
values and must land inside its stated 95 % interval and much closer than the
perturbation itself. Free sets that cannot be identified (torque constant and
resistance enter the motor law only as K_t/R; a torque limit the log never reaches does
not move the prediction) are refused.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from telemetry.cli import main
from telemetry.fit import FitError, fit
from telemetry.replay import from_table
from twin.loop import simulate
from twin.params import Params, load_params
from twin.runlog import write_csv

NOMINAL = Params()
TRUTH = {"robot.rw_inertia": 0.013472 * 1.15, "motor_rw.viscous_friction": 0.12}


@pytest.fixture(scope="module")
def perturbed_rows() -> np.ndarray:
    p = NOMINAL.replace(TRUTH)  # J_br follows J_r by half its change (twin.params.COUPLINGS)
    return simulate(p, seconds=4.0).rows


@pytest.mark.parametrize("method", ["prediction", "auto"])
def test_fit_recovers_perturbation_within_its_interval(perturbed_rows, method):
    r = fit(from_table(perturbed_rows), NOMINAL, list(TRUTH), method=method, windows=10)
    # both free parameters are the momentum balance's: "auto" fits them by it alone
    expected = "balance" if method == "auto" else "prediction"
    for e in r.estimates:
        truth = TRUTH[e.name]
        assert e.method == expected
        assert e.stderr > 0
        assert e.ci95[0] <= truth <= e.ci95[1], (e, truth)
        assert abs(e.value - truth) < 0.25 * abs(truth - e.nominal)
    if method == "prediction":
        assert r.cost < 0.2 * r.cost_nominal
    else:  # no prediction fit ran, so there is no prediction cost to compare
        assert r.evaluations == 0 and math.isnan(r.cost)
    # J_br followed J_r by half its change (twin.params.COUPLINGS): the body's own moment
    # is Table I's
    assert r.params.robot.body_pitch_inertia == pytest.approx(NOMINAL.robot.body_pitch_inertia)


def test_fit_cli_json_and_toml(perturbed_rows, tmp_path, capsys):
    log = tmp_path / "log.csv"
    write_csv(perturbed_rows, log)
    out = tmp_path / "fitted.toml"
    # the prediction fit's interval is checked here (Student t over jackknife blocks);
    # the default "auto" would take J_r from the momentum balance (test_fit_methods.py)
    code = main(["fit", str(log), "--free", "robot.rw_inertia", "--windows", "6",
                 "--method", "prediction", "--out", str(out), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    est = doc["params"]["robot.rw_inertia"]
    assert set(est) >= {"value", "stderr", "ci95", "nominal"}
    assert est["method"] == doc["method"] == "prediction"
    assert est["nominal"] == 0.013472
    low, high = est["ci95"]
    assert low < est["value"] < high
    # one jackknife block per window up to 6 (telemetry.fit.JACKKNIFE_BLOCKS): the
    # half-width is Student t's 97.5 % quantile with blocks - 1 degrees of freedom
    from scipy.stats import t as student_t

    blocks = min(6, doc["windows"])
    assert high - est["value"] == pytest.approx(
        student_t.ppf(0.975, blocks - 1) * est["stderr"], rel=1e-9)
    assert doc["identifiability"]["names"] == ["robot.rw_inertia"]
    assert doc["identifiability"]["correlation"] == [[pytest.approx(1.0)]]
    tomllib.loads(out.read_text())
    assert load_params(out).robot.rw_inertia == pytest.approx(est["value"])


def test_fit_rejects_unknown_parameter(perturbed_rows):
    with pytest.raises(FitError, match="unknown parameter"):
        fit(from_table(perturbed_rows), NOMINAL, ["robot.nope"])
    # A misspelt name points to the real one (the message used to name a missing command).
    with pytest.raises(FitError, match=r"did you mean robot\.rw_inertia"):
        fit(from_table(perturbed_rows), NOMINAL, ["robot.rw_inertai"])


def test_fit_list_names_every_fittable_parameter_with_unit(capsys):
    assert main(["fit", "--list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    # the two the user freed, with the unit and meaning of twin/params.py's fields
    assert listed["robot.rw_inertia"]["unit"] == "kg m^2"
    assert listed["motor_wheel.viscous_friction"]["doc"].startswith("B_v")
    # not physical (controller design), integer, or zero by default: not fittable
    assert not {"lqr.max_rate", "timing.physics_dt_us", "contact.rolling_friction"} & set(listed)
    assert main(["fit", "--list"]) == 0
    assert "robot.rw_inertia" in capsys.readouterr().out


@pytest.mark.parametrize("free, reason", [
    (["motor_rw.torque_constant", "motor_rw.resistance"], "cannot identify motor_rw.torque_"),
    (["robot.rw_inertia", "motor_rw.max_torque"], "cannot identify motor_rw.max_torque"),
])
def test_unidentifiable_free_set_is_refused(perturbed_rows, free, reason):
    with pytest.raises(FitError, match=reason):
        fit(from_table(perturbed_rows), NOMINAL, free, windows=6)


def test_unidentifiable_free_set_exits_2(perturbed_rows, tmp_path, capsys):
    log = tmp_path / "log.csv"
    write_csv(perturbed_rows, log)
    code = main(["fit", str(log), "--free", "motor_rw.torque_constant",
                 "motor_rw.resistance", "--windows", "6", "--out", str(tmp_path / "f.toml")])
    assert code == 2
    err = capsys.readouterr().err
    assert "nearly the same" in err and "Traceback" not in err


def test_fitted_parameters_replay_better(perturbed_rows, tmp_path, capsys):
    """The fitted TOML replays with ``telemetry replay --params`` and its plant fit of the
    reaction wheel speed beats the nominal twin's on the perturbed log."""
    log = tmp_path / "log.csv"
    write_csv(perturbed_rows, log)
    fitted = tmp_path / "fitted.toml"
    assert main(["fit", str(log), "--free", *TRUTH, "--windows", "10",
                 "--out", str(fitted)]) == 0
    capsys.readouterr()
    fits = []
    for extra in ([], ["--params", str(fitted)]):
        main(["replay", str(log), "--mode", "plant", "--out", str(tmp_path / "r"), "--json",
              *extra])
        doc = json.loads(capsys.readouterr().out)
        metric = {m["name"]: m for m in doc["metrics"]}["plant.rw_speed.h100ms.fit_pct"]
        fits.append(metric["value"])
    assert fits[1] > fits[0], fits


def test_too_few_windows_warn_that_the_intervals_are_not_to_be_trusted(perturbed_rows):
    # The jackknife's six window sets need several windows each (fit.MIN_INTERVAL_WINDOWS);
    # with 8 windows they are one or two windows apiece.
    from telemetry.fit import MIN_INTERVAL_WINDOWS

    few = fit(from_table(perturbed_rows), NOMINAL, ["robot.rw_inertia"], windows=8,
              method="prediction")
    assert few.windows < MIN_INTERVAL_WINDOWS
    assert any(w.startswith(f"only {few.windows} windows in the prediction fit")
               for w in few.warnings)
