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
from telemetry.replay.events import detect_events
from telemetry.timing import timestamp_report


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
    ev = detect_events(rows, t_s, p)
    assert run.fell_at_s is not None
    # the firmware stops on the row its estimate crosses the fall angle: the last row
    assert ev.fell_at_s == pytest.approx(run.fell_at_s)
    assert ev.fall_axis in ("roll", "pitch")
    # the push is found within two control periods of its start (a residual spans two
    # rows, and the push starts inside a period); nothing else is called a push
    assert len(ev.disturbances_s) == 1
    assert abs(ev.disturbances_s[0] - run.push_t_s) <= 2 * p.timing.control_dt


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
