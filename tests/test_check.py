"""twin check: bounds judged over seeds, exit codes, JUnit XML, baselines, the push search.

Judging is tested on hand-made run records whose verdicts follow by counting; the command
on real runs of short scenarios (2 s, one seed unless the test is about seeds) and on the
shipped examples, which are the contract the docs state.
"""

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import pytest

from twin.check import ExpectError, largest_rejected_push, parse_expect
from twin.check.expect import Bound
from twin.check.settings import RESULTS
from twin.check.suite import judge
from twin.cli import run
from twin.simulation import SimulationError
from twin.study.runmetrics import METRICS

ROOT = Path(__file__).parent.parent
EXAMPLES = ROOT / "examples" / "scenarios"

# The paper's release (roll -5 deg, pitch +5 deg) for 2 s. With the default gains (lqr,
# gy86, seed 0) roll settles at 1.26 s and the reaction wheel saturates 0.26 s; with
# eq. 38's printed gains (docs/model.md: they do not stabilize the twin's roll at 100 Hz)
# roll never settles and the wheel saturates 1.88 s of the 2 (both measured with
# `twin simulate --seconds 2 --json`, and the printed-gains parameter file for the second).
# The bounds sit between the two.
TILT = """
name = "tilt-2s"
duration = 2.0

[initial]
roll_deg = -5.0
pitch_deg = 5.0

[expect]
balanced = { min = 1 }
saturation_rw_s = { max = 0.5 }
settling_roll_s = { max = 1.8 }
"""


def records(metric, values, failed=()):
    """Run records as run_one makes them, with ``metric`` set per seed."""
    out = []
    for i, v in enumerate(values):
        rec = {k: math.nan for k in METRICS}
        rec.update({metric: v, "status": "failed" if i in failed else "ok",
                    "error": "SimulationError: NaN state" if i in failed else ""})
        out.append(rec)
    return out


def fake_case(n_seeds):
    """What judge() reads of a case: its scenario's name, its file and its seeds."""
    return SimpleNamespace(scenario=SimpleNamespace(name="x"), path="x.toml",
                           expect=SimpleNamespace(seeds=tuple(range(n_seeds))))


def check_junit(path: Path) -> ET.Element:
    """Parse a JUnit file and check the structure CI systems read: the JUnit XSDs'
    testsuites > testsuite (properties first) > testcase > failure|error, with the
    attributes the Ant/Jenkins schemas require (suite name, tests, failures, errors, time,
    timestamp, hostname; case name, classname; failure message, type) and counts that
    add up."""
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    total = {"tests": 0, "failures": 0, "errors": 0}
    for suite in root:
        assert suite.tag == "testsuite" and suite.get("name")
        cases = suite.findall("testcase")
        fails = sum(c.find("failure") is not None for c in cases)
        errors = sum(c.find("error") is not None for c in cases)
        assert int(suite.get("tests")) == len(cases)
        assert int(suite.get("failures")) == fails and int(suite.get("errors")) == errors
        assert float(suite.get("time")) >= 0.0 and suite.get("hostname")
        # xs:dateTime without a zone, as Ant's JUnit formatter writes it
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d", suite.get("timestamp"))
        props = suite.find("properties")
        assert props is not None and list(suite).index(props) == 0  # before the cases
        assert all(p.get("name") and p.get("value") is not None for p in props)
        for c in cases:
            assert c.get("name") and c.get("classname") and float(c.get("time")) >= 0.0
            for bad in (*c.findall("failure"), *c.findall("error")):
                assert bad.get("message") and bad.get("type")
        total["tests"] += len(cases)
        total["failures"] += fails
        total["errors"] += errors
    assert {k: int(root.get(k)) for k in total} == total
    return root


# --- bounds and judging (no simulation) ---

def test_a_bound_counts_seeds_and_reports_the_kth_best():
    # 4 seeds, max 2.0, fraction 0.75: 3 must meet it; the judged value is the 3rd best.
    b = Bound("settling_roll_s", high=2.0, fraction=0.75)
    case = fake_case(4)
    o = judge(case, b, records("settling_roll_s", [1.0, 1.9, math.nan, 1.5]))
    assert (o.passing, o.needed, o.measured, o.status) == (3, 3, 1.9, "pass")
    o = judge(case, b, records("settling_roll_s", [1.0, 2.1, math.nan, 1.5]))
    assert (o.passing, o.measured, o.status) == (2, 2.1, "fail")
    # a NaN (never settled) meets no bound, even a wide one
    assert not Bound("settling_roll_s", low=-1e9, high=1e9).holds(math.nan)
    # runs that raised turn a broken bound into an error
    o = judge(case, Bound("settling_roll_s", high=2.0),
              records("settling_roll_s", [1.0, 1.0, 1.0, math.nan], failed=(3,)))
    assert o.status == "error" and "NaN state" in o.message()


def test_target_and_two_sided_bounds():
    t = Bound("final_roll_deg", value=0.0, tol=0.1)
    assert t.holds(0.1) and t.holds(-0.1) and not t.holds(0.1001)
    two = Bound("peak_roll_deg", low=1.0, high=3.0)
    assert two.holds(1.0) and two.holds(3.0) and not two.holds(0.99)
    assert two.scale == 2.0 and t.scale == 0.1


def test_baseline_regression_beyond_the_margin_fails_a_holding_bound():
    b = Bound("saturation_rw_s", high=0.5)  # margin 10 % of 0.5 s = 0.05 s
    case = fake_case(1)
    base = {("x", "saturation_rw_s"): 0.20}
    assert judge(case, b, records("saturation_rw_s", [0.249]), base).status == "pass"
    worse = judge(case, b, records("saturation_rw_s", [0.26]), base)
    assert worse.status == "regression"
    assert worse.message() == ("0.26 <= 0.5 (1/1 seeds meet it, 1 needed), baseline 0.2: "
                               "worse by more than the allowed 0.05")
    # a min bound regresses downwards (allowed: 10 % of 0.5 = 0.05)
    up = Bound("rms_roll_deg", low=0.5)
    base = {("x", "rms_roll_deg"): 1.0}
    assert judge(case, up, records("rms_roll_deg", [1.2]), base).status == "pass"
    assert judge(case, up, records("rms_roll_deg", [0.96]), base).status == "pass"
    assert judge(case, up, records("rms_roll_deg", [0.9]), base).status == "regression"


@pytest.mark.parametrize("table,field", [
    ({"settling_time": {"max": 2.0}}, "expect.settling_time"),
    ({"settling_roll_s": 2.0}, "expect.settling_roll_s"),
    ({"settling_roll_s": {"max": "2"}}, "expect.settling_roll_s.max"),
    ({"settling_roll_s": {"below": 2}}, "expect.settling_roll_s.below"),
    ({"settling_roll_s": {"value": 2}}, "expect.settling_roll_s"),
    ({"peak_roll_deg": {"min": 3, "max": 2}}, "expect.peak_roll_deg"),
    ({"balanced": {"min": 1, "fraction": 1.5}}, "expect.balanced.fraction"),
    ({"seeds": 0, "balanced": {"min": 1}}, "expect.seeds"),
    ({"controller": "mpc", "balanced": {"min": 1}}, "expect.controller"),
])
def test_bad_expect_entries_name_the_field(table, field):
    with pytest.raises(ExpectError, match=field.replace(".", r"\.")):
        parse_expect(table)


def test_cli_bad_expect_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = 1.0\n[expect]\nsettling_time_s = { max = 2.0 }\n')
    assert run(["check", str(bad), "--no-progress", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "expect.settling_time_s: unknown metric" in err
    assert run(["check", str(tmp_path / "missing"), "--out", str(tmp_path)]) == 2
    good = tmp_path / "good.toml"
    good.write_text(TILT)
    capsys.readouterr()
    params = tmp_path / "p.toml"
    params.write_text("[lqr]\nmax_angle_degs = 3.0\n")
    assert run(["check", str(good), "--params", str(params), "--out", str(tmp_path)]) == 2
    assert "lqr.max_angle_degs: unknown parameter" in capsys.readouterr().err
    assert run(["check", str(good), "--seconds", "-1", "--out", str(tmp_path)]) == 2
    assert run(["check", "--max-push", str(good), "--out", str(tmp_path)]) == 2  # no push
    assert "no [[impulse]]" in capsys.readouterr().err


# --- the command on real runs ---

def test_broken_gains_turn_the_check_red_with_a_junit_file_naming_the_bound(tmp_path, capsys):
    scenario = tmp_path / "tilt.toml"
    scenario.write_text(TILT)
    common = [str(scenario), "--workers", "1", "--no-progress"]
    good = tmp_path / "good.xml"
    assert run(["check", *common, "--junit", str(good), "--out", str(tmp_path / "a")]) == 0
    assert check_junit(good).get("failures") == "0"
    broken = tmp_path / "broken.toml"
    broken.write_text('[lqr]\ngain_source = "printed"\n')
    report = tmp_path / "report.xml"
    assert run(["check", *common, "--params", str(broken), "--junit", str(report),
                "--out", str(tmp_path / "b")]) == 4
    out = capsys.readouterr().out
    assert "FAIL  tilt-2s  saturation_rw_s" in out
    root = check_junit(report)
    failed = {c.get("name"): c.find("failure") for c in root.iter("testcase")}
    assert failed["balanced >= 1"] is None  # it still balances: the other bounds catch it
    assert failed["saturation_rw_s <= 0.5"].get("message").startswith("1.88 NOT <= 0.5")
    assert failed["settling_roll_s <= 1.8"].get("message").startswith("NaN NOT <= 1.8")


def test_shipped_scenarios_pass_with_the_defaults_in_parallel(tmp_path, capsys):
    assert run(["check", str(EXAMPLES), "--workers", "2", "--no-progress", "--json",
                "--out", str(tmp_path)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ok"] and result["failed"] == 0 and result["failed_runs"] == 0
    names = {o["scenario"] for o in result["outcomes"]}
    assert names == {"paper-fig4-initial-tilt", "paper-fig7-diagonal-push",
                     "roll-torque-kick", "survey-pid-expected-fall"}
    # the expected fall holds because the PID falls: 7 of its 8 seeds (docs/check.md)
    fall = next(o for o in result["outcomes"] if o["scenario"] == "survey-pid-expected-fall"
                and o["metric"] == "balanced")
    assert fall["passing"] == 7 and fall["values"].count(0.0) == 7
    assert json.loads((tmp_path / RESULTS).read_text())["outcomes"] == result["outcomes"]


def test_baseline_same_runs_pass_better_baseline_fails(tmp_path, capsys):
    scenario = tmp_path / "tilt.toml"
    scenario.write_text(TILT)
    common = [str(scenario), "--workers", "1", "--no-progress"]
    assert run(["check", *common, "--out", str(tmp_path / "base")]) == 0
    # the same runs again: bit for bit the same values, no regression
    assert run(["check", *common, "--baseline", str(tmp_path / "base"),
                "--out", str(tmp_path / "again")]) == 0
    # a baseline in which the wheel saturated 0.1 s less: 0.26 s now is 0.1 s worse, more
    # than 10 % of the 0.5 s bound, though inside the bound
    data = json.loads((tmp_path / "base" / RESULTS).read_text())
    for o in data["outcomes"]:
        if o["metric"] == "saturation_rw_s":
            o["measured"] -= 0.1
    (tmp_path / "base" / RESULTS).write_text(json.dumps(data))
    capsys.readouterr()
    report = tmp_path / "r.xml"
    assert run(["check", *common, "--baseline", str(tmp_path / "base"), "--junit",
                str(report), "--out", str(tmp_path / "now")]) == 4
    assert "WORSE tilt-2s  saturation_rw_s" in capsys.readouterr().out
    kinds = [f.get("type") for f in check_junit(report).iter("failure")]
    assert kinds == ["regression"]
    assert run(["check", *common, "--baseline", str(tmp_path / "nowhere")]) == 2


def test_a_run_that_raises_is_exit_3(tmp_path, monkeypatch, capsys):
    from twin import loop

    def broken(*args, **kwargs):
        raise SimulationError("non-finite state at t = 0.5 s")

    monkeypatch.setattr(loop, "simulate", broken)
    scenario = tmp_path / "tilt.toml"
    scenario.write_text(TILT)
    report = tmp_path / "r.xml"
    assert run(["check", str(scenario), "--workers", "1", "--no-progress", "--junit",
                str(report), "--out", str(tmp_path)]) == 3
    assert "non-finite state" in capsys.readouterr().out
    assert check_junit(report).get("errors") == "3"


def test_coarse_push_bisection_brackets_the_threshold():
    # lqr with the true state, one seed, 0-20 N to 5 N: the full search (README, docs/
    # check.md: `twin check --max-push`, 0.08 N resolution) puts the threshold at 8.2-8.3 N,
    # so 0 and 5 N are rejected, 10 and 20 N fall: the bracket is (5, 10].
    fig7 = EXAMPLES / "paper_fig7_diagonal_push.toml"
    lqr, pid = largest_rejected_push(fig7, [("lqr", "truth"), ("pid", "gy86")], low=0.0,
                                     high=20.0, resolution=5.0, seeds=(0,))
    assert (lqr.rejected, lqr.falls) == (5.0, 10.0)
    assert lqr.runs == 4  # 0, 20, then ceil(log2(20 / 5)) = 2 rounds: 10, 5
    # the survey PID falls even without a push with the GY-86 sensors (seed 0)
    assert pid.rejected is None and pid.falls == 0.0 and pid.runs == 1
