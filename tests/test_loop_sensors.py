"""The closed loop with sensors: determinism, balance, backlash effect, CLI contract."""

import json

import numpy as np
import pybullet
import pytest

from twin.cli import run
from twin.loop import ClosedLoop, simulate
from twin.metrics import estimator_rms_deg
from twin.params import Params
from twin.runlog import to_csv_text
from twin.scenario import Initial, Scenario
from twin.simulation import Simulation, SimulationPool

PAPER = Scenario(initial=Initial(roll=np.radians(-5.0), pitch=np.radians(5.0)))


def test_same_seed_byte_identical_log_other_seed_differs():
    # Gymnasium-style determinism check: two same-seed rollouts give the same bytes.
    a = to_csv_text(simulate(seconds=1.0, seed=11, scenario=PAPER).rows)
    b = to_csv_text(simulate(seconds=1.0, seed=11, scenario=PAPER).rows)
    c = to_csv_text(simulate(seconds=1.0, seed=12, scenario=PAPER).rows)
    assert a == b
    assert a != c


def test_lqr_balances_with_gy86_sensors_and_logs_readings():
    r = simulate(seconds=3.0, seed=0, scenario=PAPER)
    assert not r.fell
    rows = r.rows
    # The raw readings are really in the log: az near +1 g = 16384 LSB at ±2 g.
    assert np.median(rows["imu_az"]) == pytest.approx(16384, rel=0.05)
    assert np.all(np.isfinite(rows["est_roll"])) and np.any(rows["enc_rw"] != 0)
    # Estimator error against truth: bounded by the accelerometer-bias and transient
    # budget (a 5 mg residual bias alone is 0.3 deg); 1.5 deg flags a broken chain.
    rms = estimator_rms_deg(rows)
    assert rms["roll"] < 1.5 and rms["pitch"] < 1.5


def test_backlash_changes_behaviour():
    # Same seed, 6 deg of backlash in both gearboxes against none. Measured with the
    # default (derived) gains: pitch RMS 0.32 -> 0.54 deg (x1.7), roll 0.08 -> 0.21 deg.
    # The run is deterministic, so require a 1.5x rise in pitch and a 5 % change in roll.
    def rms(band):
        p = Params().replace({"actuation.backlash_rw_deg": band,
                              "actuation.backlash_wheel_deg": band})
        rows = simulate(p, seconds=4.0, seed=3, scenario=PAPER).rows
        return (float(np.sqrt(np.mean(rows["true_pitch"][100:] ** 2))),
                float(np.sqrt(np.mean(rows["true_roll"][100:] ** 2))))

    (p0, r0), (p6, r6) = rms(0.0), rms(6.0)
    assert p6 > 1.5 * p0
    assert r6 != pytest.approx(r0, rel=0.05)


def test_cli_summary_keys(tmp_path, capsys):
    # survey-lqr balances the paper's scenario with GY-86 sensors in 5 of 5 seeds
    # (docs/sensors-and-control.md's table), so a fall here is a defect: exit 0 required.
    code = run(["simulate", "--seconds", "0.3", "--seed", "5", "--controller", "survey-lqr",
                "--json", "--no-plot", "--out", str(tmp_path)])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["fell"] is False
    assert summary["controller"] == "survey-lqr" and summary["seed"] == 5
    assert {"estimator_rms_roll_deg", "estimator_rms_pitch_deg"} <= set(summary)


def test_cli_bad_scenario_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[impulse]]\nkind = 'kick'\n")
    assert run(["simulate", "--scenario", str(bad), "--no-plot", "--out", str(tmp_path)]) == 2
    assert "impulse[0].kind" in capsys.readouterr().err


def test_a_run_on_a_pooled_simulation_logs_the_same_bytes_as_on_a_new_one():
    # A ClosedLoop given a SimulationPool takes its simulation from there and gives it
    # back restored to its just-built state (PyBullet saveState/restoreState, contact
    # cache included). A run after another run, even one that ended with the robot fallen
    # elsewhere, must log exactly what the same run logs on a simulation of its own (no
    # pool: the loop builds one and closes it).
    params = Params()

    def play(loop: ClosedLoop, steps: int) -> list:
        rows = []
        with loop:
            for _ in range(steps):
                rows.append(loop.step())
                if loop.fell:
                    break
        return rows

    alone = ClosedLoop(params, seed=1)
    reference = play(alone, 150)
    with pytest.raises(pybullet.error):  # leaving the loop closed the world it built
        alone.sim.joint_state()
    with SimulationPool() as pool:
        first = ClosedLoop(params, seed=1, pool=pool)
        built = first.sim
        assert play(first, 150) == reference
        fall = ClosedLoop(params, controller=lambda x: np.zeros(2), sensors="truth", pool=pool,
                          scenario=Scenario(name="fall", initial=Initial(roll=np.radians(10.0))))
        assert fall.sim is built
        play(fall, 1000)
        assert fall.fell
        again = ClosedLoop(params, seed=1, pool=pool)
        assert again.sim is built
        assert play(again, 150) == reference


def test_a_loop_refuses_a_simulation_of_another_world():
    other = Params().replace({"contact.lateral_friction": 0.5})
    with Simulation(other) as sim, pytest.raises(ValueError, match="other robot, contact"):
        ClosedLoop(Params(), sim=sim)
