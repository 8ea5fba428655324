"""Per-run figures on hand-made logs whose answers follow in closed form."""

import math

import numpy as np
import pytest

from twin import runlog
from twin.params import Params
from twin.study.runmetrics import METRICS, run_metrics

P = Params()
TS = P.timing.control_dt  # 0.01 s (Sec. III)


def log(n: int) -> np.ndarray:
    rows = runlog.empty(n)
    rows["t_us"] = np.arange(n) * P.timing.control_dt_us
    for c in ("true_roll", "true_pitch", "true_rw_speed", "true_wheel_speed",
              "true_pitch_rate", "duty_rw", "duty_wheel", "torque_rw", "torque_wheel"):
        rows[c] = 0.0
    return rows


def test_constant_torque_and_speed_give_tau_omega_t():
    rows = log(100)
    rows["torque_rw"], rows["true_rw_speed"] = 0.5, -4.0  # |τ ω| = 2 W for 1 s
    rows["torque_wheel"], rows["true_wheel_speed"] = -0.25, 2.0  # 0.5 W, pitch rate 0
    m = run_metrics(rows, fell=False, seconds=1.0, params=P)
    assert m["energy_j"] == pytest.approx(2.5)
    assert m["peak_rw_speed_rad_s"] == 4.0 and m["peak_torque_wheel_nm"] == 0.25
    assert m["balanced"] == 1.0 and math.isnan(m["time_to_fall_s"])
    assert set(m) == set(METRICS)


def test_rms_of_a_sine_and_saturation_time():
    n = 400
    rows = log(n)
    t = rows["t_us"] * 1e-6
    rows["true_roll"] = np.deg2rad(2.0 * np.sin(2 * np.pi * t))  # 4 whole periods
    rows["duty_rw"][:37] = 1.0  # 37 saturated steps
    rows["torque_wheel"][50:53] = P.motor_wheel.max_torque  # 3 at the gearbox limit
    m = run_metrics(rows, fell=False, seconds=n * TS, params=P)
    assert m["rms_roll_deg"] == pytest.approx(2.0 / math.sqrt(2), rel=1e-9)  # A/√2
    assert m["peak_roll_deg"] == pytest.approx(2.0, rel=1e-3)
    assert m["saturation_rw_s"] == pytest.approx(37 * TS)
    assert m["saturation_wheel_s"] == pytest.approx(3 * TS)
    # t >= 1 s: 3 whole periods of the sine, none of the saturated steps
    assert m["rms_roll_after_1s_deg"] == pytest.approx(2.0 / math.sqrt(2), rel=1e-9)
    assert m["rms_pitch_after_1s_deg"] == 0.0 and m["saturation_rw_after_1s_frac"] == 0.0


def test_after_1s_figures_see_only_the_steady_part():
    rows = log(300)
    rows["true_roll"][:100] = np.deg2rad(5.0)  # the initial tilt, gone at 1 s
    rows["true_roll"][100:] = np.deg2rad(0.5)
    rows["duty_rw"][150:225] = 1.0  # saturated for 75 of the 200 steady steps
    m = run_metrics(rows, fell=False, seconds=3.0, params=P)
    assert m["rms_roll_after_1s_deg"] == pytest.approx(0.5)
    assert m["saturation_rw_after_1s_frac"] == pytest.approx(75 / 200)
    assert math.isnan(run_metrics(rows, fell=True, seconds=3.0,
                                  params=P)["rms_roll_after_1s_deg"])


def test_a_fall_has_its_time_and_no_settling_time():
    rows = log(50)
    rows["true_pitch"] = np.deg2rad(np.linspace(0.0, 49.0, 50))  # crosses 30° at step 31
    m = run_metrics(rows, fell=True, seconds=0.5, params=P)
    assert m["balanced"] == 0.0
    assert m["time_to_fall_s"] == pytest.approx(31 * TS)
    assert math.isnan(m["settling_pitch_s"])


def test_an_empty_log_is_all_nan_and_not_balanced():
    m = run_metrics(log(0), fell=False, seconds=0.0, params=P)
    assert m["balanced"] == 0.0 and math.isnan(m["rms_roll_deg"])


def test_settling_after_a_disturbance_is_measured_from_the_disturbance():
    # Two pushes at 1 s and 6 s, each followed by exp(-(t - t0)) [deg]: inside 2 % of the
    # window's peak from -ln 0.02 = 3.912 s after each push on (the closed form of
    # tests/test_loop.py), i.e. 3.92 s on the 10 ms grid; from release that would be 9.92 s.
    rows = log(1000)
    t = rows["t_us"] * 1e-6
    y = np.where(t >= 1.0, np.exp(-(t - 1.0)), 0.0)
    y = np.where(t >= 6.0, 2.0 * np.exp(-(t - 6.0)), y)
    rows["true_roll"] = np.deg2rad(y)
    m = run_metrics(rows, fell=False, seconds=10.0, params=P, disturbances=(6.0, 1.0))
    assert m["disturbance_settling_roll_s"] == pytest.approx(3.92, abs=0.011)
    assert m["settling_roll_s"] == pytest.approx(9.92, abs=0.011)
    assert m["disturbance_settling_pitch_s"] == 0.0  # pitch stays at zero: settled at once
    assert math.isnan(run_metrics(rows, fell=False, seconds=10.0,
                                  params=P)["disturbance_settling_roll_s"])  # no impulse
    # a push whose window ends before it settles (the next push 1 s later) never settles
    late = run_metrics(rows, fell=False, seconds=10.0, params=P, disturbances=(1.0, 2.0))
    assert math.isnan(late["disturbance_settling_roll_s"])
