"""The closed-loop threshold-calibration script, small: one log per kind and set, 2 s.

The full run (``python -m telemetry.replay.calibrate_closedloop -n 25``) is what
docs/replay.md and :data:`telemetry.replay.metrics.MEASURED_CLOSED_LOOP_THRESHOLDS`
quote; this checks the rule and that the script keeps its promises on any population.
"""

from __future__ import annotations

import pytest

from telemetry.replay import calibrate_closedloop as ccl
from telemetry.replay.metrics import MEASURED_CLOSED_LOOP_THRESHOLDS, Thresholds


def test_gross_threshold_rule() -> None:
    # worst amplitude relative difference 1.13 (a spectral peak's 3.0 does not count):
    # 1.25 * 1.13 = 1.41, rounded up to a multiple of 0.5
    nominal = [{"closed_loop.peak_pitch.rel_diff": 1.13, "closed_loop.rms_roll.rel_diff": 0.2,
                "closed_loop.spectral_peak_roll.rel_diff": 3.0}]
    assert ccl.gross_threshold(nominal) == pytest.approx(1.5)
    prof = ccl.profile(1.5)
    th = Thresholds().measured_profile().with_overrides(prof)
    assert th.lookup("closed_loop.envelope_rw_speed.rel_diff") == 1.5
    assert th.lookup("closed_loop.spectral_peak_roll.rel_diff") is None
    assert th.lookup("closed_loop.fall_mismatch") == 0.5
    # the shipped defaults are this profile (at the threshold the full run printed)
    shipped = MEASURED_CLOSED_LOOP_THRESHOLDS["closed_loop.rms_roll.rel_diff"]
    assert ccl.profile(shipped) == MEASURED_CLOSED_LOOP_THRESHOLDS


def test_cli_prints_the_profile_and_rates(capsys) -> None:
    assert ccl.main(["-n", "1", "--seconds", "2"]) == 0
    out = capsys.readouterr()
    assert "MEASURED_CLOSED_LOOP_THRESHOLDS = {" in out.out
    assert "held_out: false alarms" in out.out and "calibrate: changed 1/1" in out.err
    # every nominal calibration log passes by construction
    assert "calibration: false alarms 0 %" in out.out
