"""Plant replay: a log from the twin's own parameters passes, a perturbed robot fails.

Expected values: a log made by the twin with the parameters it is replayed with can
only differ by the restart (rolling-without-slip placement at the static contact depth),
so every default threshold passes; +15 % reaction wheel inertia (J_br moved by half the
change so the body link is unchanged) makes the wheel respond 13 % slower to the same
torque, which the named fit-of-change and RMSE thresholds catch (margins measured in
docs/replay.md).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from telemetry.replay import Thresholds, from_table, load_log, plant, replay, write_report
from telemetry.replay.calibration import twin_calibration
from telemetry.replay.example import PERTURBATION, make_example
from telemetry.replay.metrics import SMOOTHED_PLANT_THRESHOLDS
from twin import runlog
from twin.loop import simulate
from twin.params import ParameterError, Params

NOMINAL = Params()
HEAVY_RW = NOMINAL.replace({k: v for k, v in PERTURBATION.items() if k.startswith("robot.")})


@pytest.fixture(scope="module")
def nominal_log() -> np.ndarray:
    return simulate(NOMINAL, seconds=3.0).rows


@pytest.fixture(scope="module")
def heavy_log() -> np.ndarray:
    return simulate(HEAVY_RW, seconds=3.0).rows


def test_same_parameters_pass(nominal_log, tmp_path):
    r = replay(from_table(nominal_log), "plant", NOMINAL)
    assert r.passed, [m.name for m in r.failed]
    assert r.metric("plant.windows").value >= 10
    # the twin predicts itself: roll after 200 ms within 0.05 deg
    assert r.metric("plant.roll.h200ms.rmse").value < np.radians(0.05)
    write_report(r, tmp_path)
    assert {p.name for p in tmp_path.iterdir()} >= {"report.html", "metrics.json",
                                                   "aligned.csv", "traces.png"}
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["passed"] is True and doc["mode"] == "plant"
    html = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64," in html and "<img" in html


def test_perturbed_robot_fails_named_thresholds(heavy_log):
    r = replay(from_table(heavy_log), "plant", NOMINAL)
    failed = {m.name for m in r.failed}
    assert not r.passed
    assert {"plant.rw_speed.h10ms.fit_pct", "plant.roll.h200ms.rmse"} <= failed
    # pitch dynamics do not involve J_r: its short-horizon fit still passes
    assert "plant.pitch.h10ms.fit_pct" not in failed


def test_aligned_table_columns(nominal_log):
    r = replay(from_table(nominal_log), "plant", NOMINAL)
    t = r.table
    assert {"t_s", "real.roll", "twin.roll", "real.duty_rw", "window", "k_steps"} <= set(t)
    n = len(nominal_log)
    assert all(len(v) == n for v in t.values())
    # at each window start the twin is the logged state (it restarts from it)
    starts = t["k_steps"] == 0
    np.testing.assert_array_equal(t["twin.roll"][starts], t["real.roll"][starts])


def test_threshold_override_and_invalid_inertia(heavy_log):
    loose = Thresholds().with_overrides({"plant.*": False})
    r = replay(from_table(heavy_log), "plant", NOMINAL, loose)
    assert r.passed
    # J_r up with J_br set independently to Table I's: the body tensor is invalid, and
    # Params says so (J_r alone moves J_br along, twin.params.COUPLINGS).
    with pytest.raises(ParameterError, match="triangle inequality"):
        NOMINAL.replace({"robot.rw_inertia": 0.0155, "robot.body_rw_pitch_inertia": 0.03937})


def test_gap_in_log_is_reported_not_raised(nominal_log):
    rows = np.delete(nominal_log, np.arange(100, 103))  # three lost frames
    r = replay(from_table(rows), "plant", NOMINAL)
    assert r.metric("plant.windows").value >= 8
    assert any("gap" in n or "windows" in n for n in r.notes)


def test_sensor_comparison_reported(nominal_log):
    # the twin predicts itself; encoders count the same joint motion (quantization
    # only: |increment error| <= 1 count), the gyro sees noise, DLPF lag and scale error
    cal = twin_calibration(NOMINAL, seed=0)
    r = replay(from_table(nominal_log, calibration=cal), "plant", NOMINAL)
    names = {m.name for m in r.metrics}
    for ch in ("gyro_x", "gyro_y", "enc_rw", "enc_wheel"):
        assert {f"sensors.{ch}.{s}" for s in ("rmse", "max", "bias", "fit_pct")} <= names
        assert r.metric(f"sensors.{ch}.fit_pct").threshold is None  # reported only
    assert r.metric("sensors.enc_rw.max").value <= 1.0 + 1e-9
    assert abs(r.metric("sensors.enc_rw.bias").value) < 0.05
    assert r.metric("sensors.gyro_x.fit_pct").value > 80.0
    assert {"real.gyro_x", "twin.gyro_x", "real.enc_rw", "twin.enc_rw"} <= set(r.table)
    # without the zero-rate offsets the calibrated-away gyro offset shows up as bias
    raw = replay(from_table(nominal_log), "plant", NOMINAL)
    lsb = NOMINAL.imu.gyro_lsb_per_rad_s
    shift = raw.metric("sensors.gyro_y.bias").value - r.metric("sensors.gyro_y.bias").value
    assert shift == pytest.approx(-cal.gyro_offset[1] * lsb, rel=0.05)


def test_field_logs_nominal_passes_perturbed_fails(tmp_path):
    # emulator journals (no true state: the smoothed reference and its field-log
    # profile, calibrated on firmware-style logs of other robots, docs/replay.md)
    nominal = tmp_path / "nominal.journal"
    make_example(nominal, seed=11, perturbed=False)
    r = replay(load_log(nominal), "plant", NOMINAL)
    assert r.passed, [(m.name, m.value) for m in r.failed]
    gate = "plant.rw_balance.inertia_pct"
    assert r.metric(gate).threshold == SMOOTHED_PLANT_THRESHOLDS[gate]
    assert r.metric("plant.wheel_speed.h50ms.fit_pct").threshold is None
    assert r.metric("sensors.gyro_x.fit_pct").threshold is None


@pytest.mark.parametrize("sensors, overrides", [
    ("gy86", {}),
    ("truth", {"actuation.backlash_rw_deg": 2.0, "actuation.backlash_wheel_deg": 1.0}),
])
def test_replay_reproduces_the_twins_own_run(sensors, overrides):
    # Plant replay and the closed loop share one actuator (twin.motor.Actuator) and
    # restart the twin the same way (world as built, then reset to the state), so a
    # window that starts where the run started, driven by the run's logged duties,
    # must retrace the run. Expected: the run's own logged true states and mean motor
    # torques. The only input that differs is the restart state: the logged state is the
    # run's reset state read back from PyBullet (quaternion to Euler angles), a few ulp
    # off (1.4e-17 rad of the 5 deg tilt); over the 200 ms window the dynamics grow that
    # to 1e-16 (GY-86 run) ... 5e-14 (true-state run with backlash) on this machine.
    # Tolerance 1e-12 (rad, rad/s, N m) leaves a factor 20 for another CPU's rounding.
    # Later windows restart at the static contact depth with yaw 0, a contact state the
    # run never had exactly (and, with backlash, rotors centred in their bands): they
    # differ by ~1e-3 rad/s without backlash, which is the restart error the thresholds
    # allow for, not a float tolerance.
    params = NOMINAL.replace(overrides)
    rows = simulate(params, seconds=0.3, sensors=sensors, seed=3).rows
    steps = 20
    pred = plant.predict_windows(rows, params, np.array([0]), steps)
    logged = runlog.states(rows, "true")[: steps + 1]
    np.testing.assert_allclose(pred.predicted[0], logged, rtol=0, atol=1e-12)
    torques = np.column_stack([rows["torque_rw"], rows["torque_wheel"]])[:steps]
    np.testing.assert_allclose(pred.torques[0], torques, rtol=0, atol=1e-12)
    # the check can fail: a 3 % slower duty low-pass moves the trajectory by ~0.1 rad/s
    slower = params.replace({"motor_rw.lpf_cutoff": 29.0})
    moved = plant.predict_windows(rows, slower, np.array([0]), steps).predicted[0]
    assert np.max(np.abs(moved - logged)) > 1e-6
