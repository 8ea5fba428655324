"""Events (fall, pushes), timestamp irregularities and the time range of a replay.

The logs are the twin's own firmware-style runs (telemetry.replay.firmware_example), so
the truth is known: when the push acted (the scenario's impulse) and when the firmware's
estimate crossed the fall angle (it stops there).
"""

from __future__ import annotations

import numpy as np
import pytest

from telemetry.replay import ReplayError, firmware_example, replay
from telemetry.replay.align import contiguous_segments
from telemetry.replay.calibration import Calibration
from telemetry.replay.events import PUSH_Z, detect_events
from telemetry.replay.reference import smooth_reference
from telemetry.timing import timestamp_report
from twin.params import Params


def smoothed_of(run: firmware_example.FirmwareRun, rows: np.ndarray):
    """The reference smoother over a firmware run's readings, with its level calibration
    (as replay smooths a field log)."""
    return smooth_reference(rows, firmware_example.logged_params(),
                            Calibration(*run.calibration))


@pytest.fixture(scope="module")
def fallen():
    """A 9 s run pushed too hard at about 8 s: it falls (built robot, run 1)."""
    rng = np.random.default_rng([1, 0xB0B])
    run = firmware_example.run_robot(firmware_example.built_robot(rng), 9.0, 1,
                                     force_n=firmware_example.FALL_PUSH_N)
    return run, firmware_example.firmware_table(run)


def test_fall_and_push_found_where_they_happened(fallen) -> None:
    run, rows = fallen
    p = firmware_example.logged_params()
    t_s = np.arange(len(rows)) * p.timing.control_dt
    ev = detect_events(rows, t_s, p, smoothed_of(run, rows))
    assert run.fell_at_s is not None
    # the firmware stops on the row its estimate crosses the fall angle: the last row
    assert ev.fell_at_s == pytest.approx(run.fell_at_s)
    assert ev.fall_axis in ("roll", "pitch")
    # the push is found within two control periods of its start (a residual spans two
    # rows, and the push starts inside a period); nothing else is called a push
    assert len(ev.disturbances_s) == 1
    assert abs(ev.disturbances_s[0] - run.push_t_s) <= 2 * p.timing.control_dt


def test_without_readings_the_rate_residual_finds_the_push(fallen) -> None:
    # the same run as a log with only the true state (IMU readings zero, as a twin log
    # without sensors has them): no smoother, the one-step rate residual instead
    run, _ = fallen
    rows = run.rows.copy()
    for axis in ("ax", "ay", "az", "gx", "gy", "gz"):
        rows[f"imu_{axis}"] = 0
    p = firmware_example.logged_params()
    t_s = np.arange(len(rows)) * p.timing.control_dt
    ev = detect_events(rows, t_s, p)
    assert len(ev.disturbances_s) == 1
    assert abs(ev.disturbances_s[0] - run.push_t_s) <= 2 * p.timing.control_dt


def test_push_along_the_travel_direction_found_in_a_firmware_log() -> None:
    # nominal calibration log 2 of python -m telemetry.replay.calibrate (cut at 9 s): its
    # 3.7 N push at 7.78 s is along the travel direction (heading 9.5 degrees off it),
    # where the rate residual, noisy with the wheel speed's encoder differences, stays
    # below 6 spreads over the whole log (its threshold is 8) and misses it. The
    # smoother's disturbance forces find it within a control period of its start, and
    # nothing else; estimator mode is the cheapest replay that reports events
    log, run = firmware_example.field_log("nominal", 9.0, 2)
    res = replay(log, "estimator", firmware_example.logged_params())
    found = res.events["disturbances_s"]
    assert len(found) == 1
    assert abs(found[0] - run.push_t_s) <= Params().timing.control_dt
    assert res.events["peak_scores"][0] > PUSH_Z
    assert res.events["quiet_peak_score"] < PUSH_Z


def test_heavier_wheel_and_larger_release_are_not_pushes() -> None:
    # a model error the smoother's disturbance forces absorb as the robot moves, not in a
    # burst: a reaction wheel 15 % heavier than the twin's (mass and moment of inertia),
    # released from 5 degrees in roll and pitch, no push (force 0); the firmware's LQR is
    # the nominal one, as in every firmware log
    r = Params().robot
    robot = {"robot.rw_mass": 1.15 * r.rw_mass, "robot.rw_inertia": 1.15 * r.rw_inertia}
    run = firmware_example.run_robot(robot, 6.0, 5, force_n=0.0, release_deg=(5.0, 5.0))
    assert run.fell_at_s is None
    rows = firmware_example.firmware_table(run)
    p = firmware_example.logged_params()
    t_s = np.arange(len(rows)) * p.timing.control_dt
    ev = detect_events(rows, t_s, p, smoothed_of(run, rows))
    assert ev.disturbances_s == []
    assert ev.quiet_peak_score is not None and ev.quiet_peak_score < PUSH_Z


def test_closed_loop_fails_when_only_the_log_fell(fallen) -> None:
    run, rows = fallen
    from telemetry.replay import from_table

    res = replay(from_table(rows), "closed-loop", firmware_example.logged_params())
    assert res.events["fell_at_s"] == pytest.approx(run.fell_at_s)
    assert res.metric("closed_loop.log_fell").value == 1.0
    assert res.metric("closed_loop.twin_fell").value == 0.0
    assert not res.metric("closed_loop.fall_mismatch").passed
    assert not res.passed
    # a log that fell never recovered: no recovery time that is really its length
    names = {m.name for m in res.metrics}
    assert "closed_loop.recovery_roll.log" not in names


def test_time_range_and_bad_range(fallen) -> None:
    _, rows = fallen
    from telemetry.replay import from_table

    p = firmware_example.logged_params()
    res = replay(from_table(rows), "plant", p, start_s=1.0, end_s=3.0, max_windows=3)
    assert res.log_info["rows"] == 200  # 2 s of 10 ms rows
    assert res.events["fell_at_s"] is None  # the fall is outside the range
    with pytest.raises(ReplayError, match="no rows between"):
        replay(from_table(rows), "plant", p, start_s=50.0, end_s=60.0)
    with pytest.raises(ReplayError, match="not a time range"):
        replay(from_table(rows), "plant", p, start_s=3.0, end_s=1.0)
    with pytest.raises(ReplayError, match="before the log's first row"):
        replay(from_table(rows), "plant", p, start_s=-1.0)
    with pytest.raises(ReplayError, match="--end nan: not a finite time"):
        replay(from_table(rows), "plant", p, end_s=float("nan"))


def test_timestamp_irregularities_counted() -> None:
    # 10 ms rows: one late row (+1 ms, then back), one clock step (11 ms interval, the
    # rest shifted), two rows missing (a 30 ms interval), one reversal
    t_ms = [0, 10, 21, 30, 41, 51, 81, 91, 90, 100]
    rep = timestamp_report(np.array(t_ms) * 1000)
    assert rep.period_us == 10000
    assert (rep.jitter, rep.steps, rep.gaps, rep.missing_rows, rep.reversals) == (1, 1, 1, 2, 1)
    # replay segments are cut at the gap and the reversal only
    segs = contiguous_segments(np.array(t_ms) * 1000, 10000)
    assert [(s.start, s.stop) for s in segs] == [(0, 6), (6, 8), (8, 10)]
