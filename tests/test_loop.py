"""Balancing with the true state (sensors="truth"): the paper's scenario with the default
gains (the Bryson DLQR designed on the derived model, ``lqr.gain_source = "derived"``)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from twin import runlog
from twin.loop import ClosedLoop, simulate
from twin.metrics import settling_time, summarize
from twin.params import Params
from twin.study.runmetrics import METRICS


@pytest.fixture(scope="module")
def paper_run():
    return simulate(Params(), seconds=10.0, sensors="truth")


def test_balances_the_paper_scenario(paper_run):
    # Sec. V: from φ0 = -5°, ψ0 = +5° the DLQR stabilizes without saturating torque.
    # Bound: after 10 s both angles are inside half the 2 % settling band of the 5° start
    # (0.1°), i.e. settled with margin; the torque bound is the gearbox limit (Table I).
    r = paper_run
    assert not r.fell
    s = summarize(r.rows, fell=r.fell, seconds=r.seconds, rt_factor=r.rt_factor)
    assert s["final_roll_deg"] < 0.05 and s["final_pitch_deg"] < 0.05
    assert s["settling_roll_s"] is not None and s["settling_pitch_s"] is not None
    assert s["peak_torque_rw_nm"] < Params().motor_rw.max_torque


def test_first_row_is_the_initial_condition(paper_run):
    first = paper_run.rows[0]
    assert first["t_us"] == 0
    assert np.rad2deg(first["true_roll"]) == pytest.approx(-5.0)
    assert np.rad2deg(first["true_pitch"]) == pytest.approx(5.0)
    assert np.all(np.diff(paper_run.rows["t_us"]) == Params().timing.control_dt_us)


def test_printed_roll_gains_do_not_stabilize_the_consistent_twin():
    # docs/model.md: Φ − ΓK with eq. 38's roll gains has spectral radius 1.006 on the
    # derived model: the roll oscillation grows instead of decaying.
    r = simulate(Params().replace({"lqr.gain_source": "printed"}), seconds=10.0,
                 sensors="truth")
    roll = np.abs(r.rows["true_roll"])
    early = roll[200:400].max()  # 2-4 s
    late = roll[800:1000].max()  # 8-10 s
    assert late > early


def test_same_run_twice_is_identical():
    a = simulate(Params(), seconds=1.0, sensors="truth")
    b = simulate(Params(), seconds=1.0, sensors="truth")
    assert runlog.to_csv_text(a.rows) == runlog.to_csv_text(b.rows)


def test_run_log_round_trips_through_csv(tmp_path, paper_run):
    path = tmp_path / "run.csv"
    runlog.write_csv(paper_run.rows[:50], path)
    back = runlog.read_csv(path)
    assert runlog.to_csv_text(back) == runlog.to_csv_text(paper_run.rows[:50])


def test_fall_stops_the_run():
    r = simulate(Params().replace({"motor_rw.supply_voltage": 0.1}), seconds=5.0,
                 roll0_deg=-10.0, sensors="truth")
    assert r.fell
    assert r.seconds < 5.0


def test_settling_time_closed_form():
    t = np.arange(0, 5, 0.01)
    y = np.exp(-t)  # |y| < 0.02 from t = -ln 0.02 = 3.912 s on
    assert settling_time(t, y) == pytest.approx(3.92, abs=0.011)
    assert settling_time(t, np.sin(t)) is None


def _twin(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "twin", *args], capture_output=True,
                          text=True, timeout=300)


def test_simulate_json_contract(tmp_path):
    res = _twin("simulate", "--seconds", "2", "--json", "--out", str(tmp_path), "--no-plot")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""  # no progress bar when stderr is not a terminal
    out = json.loads(res.stdout)
    # the study table's figure names, one for one (twin.study.runmetrics.METRICS)
    assert {"fell", "seconds", "rt_factor", *METRICS} <= set(out)
    assert out["disturbance_settling_roll_s"] is None  # no impulse in the paper's scenario
    assert (tmp_path / "run.csv").exists()


def test_simulate_writes_a_plot(tmp_path):
    res = _twin("simulate", "--seconds", "0.5", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    # A smoke test of the file only (what is drawn is twin.plots' concern): a PNG
    # (its 8-byte signature), not truncated (even empty axes at this size are > 10 kB).
    png = (tmp_path / "run.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "balanced" in res.stdout


def test_bad_parameter_file_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nwheel_mass = -0.3\n")
    res = _twin("simulate", "--params", str(bad), "--seconds", "0.1")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "robot.wheel_mass" in res.stderr
    assert "Traceback" not in res.stderr


def test_model_json_contract():
    res = _twin("model", "--json")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""  # no progress bar when stderr is not a terminal
    out = json.loads(res.stdout)
    assert out["states"] == list(runlog.STATE_NAMES)
    assert out["inputs"] == list(runlog.INPUT_NAMES)
    for name in ("paper", "derived", "identified"):
        m = out[name]
        assert np.shape(m["A"]) == (6, 6) and np.shape(m["B"]) == (6, 2)
        assert np.shape(m["eig"]) == (6, 2)
    for name in ("paper", "derived"):
        assert np.shape(out[name]["Phi"]) == (6, 6)
        assert np.shape(out[name]["Gamma"]) == (6, 2)
        assert np.shape(out[name]["K"]) == (2, 6)


def test_non_positive_duration_is_a_usage_error():
    res = _twin("simulate", "--seconds", "-1")
    assert res.returncode == 2
    assert "positive number of seconds" in res.stderr


def test_sense_and_actuate_alternate():
    # step() is actuate(controller(sense())); calling the halves out of turn would sample
    # a step twice (the estimator updated twice) or run a period on no sample
    with ClosedLoop(sensors="truth") as loop:
        with pytest.raises(RuntimeError, match="sense"):
            loop.actuate(np.zeros(2))
        loop.sense()
        with pytest.raises(RuntimeError, match="actuate"):
            loop.sense()
        row = loop.actuate(np.zeros(2))
    assert row["seq"] == 0
