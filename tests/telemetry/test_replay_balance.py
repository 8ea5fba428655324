"""Plant replay's reaction-wheel momentum balance (telemetry/replay/balance.py).

The logs are simulated firmware logs (telemetry.replay.firmware_example, as the
calibration script makes them): the robot's true J_r is known from its draw, so the
reported estimate is checked against it; the gate is the shipped field-log profile's
(telemetry/replay/metrics.py, calibrated by ``python -m telemetry.replay.calibrate``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from telemetry.momentum import WheelBalance
from telemetry.replay import replay
from telemetry.replay.balance import PREFIX, gap, metrics_of
from telemetry.replay.firmware_example import field_log, logged_params
from telemetry.replay.metrics import SMOOTHED_PLANT_THRESHOLDS, Thresholds

GATES = {k: v for k, v in SMOOTHED_PLANT_THRESHOLDS.items() if k.startswith(PREFIX)}


def _replay(kind: str, run: int, **kw):
    log, fw_run = field_log(kind, 12.0, run)
    return replay(log, "plant", logged_params(), **kw), fw_run


def _balance(result) -> dict[str, float]:
    return {m.name: m for m in result.metrics if m.name.startswith(PREFIX)}


def test_the_shipped_profile_gates_the_balance() -> None:
    assert GATES, "the field-log profile has no reaction-wheel balance gate"


def test_changed_robot_is_measured_near_its_truth_and_fails_the_gate() -> None:
    # run 0 of the changed population (also tests/telemetry/test_momentum.py): a reaction
    # wheel 10-20 % heavier than the twin's, drawn; the truth is the draw
    r, fw_run = _replay("changed", 0)
    truth_pct = 100.0 * (fw_run.robot["robot.rw_inertia"] / logged_params().robot.rw_inertia
                         - 1.0)
    got = _balance(r)
    pct = got[PREFIX + "inertia_pct"].value
    se = got[PREFIX + "inertia_se_pct"].value
    assert truth_pct > 9.0  # at least 10 % heavier, less 3 % of build spread
    assert abs(pct - truth_pct) <= 1.96 * se  # the 95 % interval holds the truth
    lo, hi = r.to_json()["rw_balance"]["inertia_ci95"]
    assert lo <= fw_run.robot["robot.rw_inertia"] <= hi
    gated = [m for m in got.values() if m.threshold is not None]
    assert gated and all(m.name in GATES for m in gated)
    assert not all(m.passed for m in gated)
    assert not r.passed
    assert any(n.startswith("reaction wheel, from its momentum balance") and
               f"{pct:+.1f} % vs the twin" in n for n in r.notes)


def test_nominal_robot_passes() -> None:
    # run 1 of the nominal population (test_momentum.py: J_r within the build spread)
    r, _ = _replay("nominal", 1)
    gated = [m for m in _balance(r).values() if m.threshold is not None]
    assert gated and all(m.passed for m in gated)
    assert r.passed, [(m.name, m.value) for m in r.failed]


@pytest.fixture(scope="module")
def short_log():
    return field_log("nominal", 4.0, 2)[0]


def test_a_log_that_cannot_have_the_balance_is_not_failed_by_its_absence(short_log) -> None:
    # 1.2 s of log: at most two 0.5 s windows, the balance needs three
    r = replay(short_log, "plant", logged_params(), start_s=2.0, end_s=3.2)
    assert not _balance(r)
    reason = r.to_json()["rw_balance"]["reason"]
    assert "usable windows" in reason
    assert any(n.startswith("reaction wheel: no momentum balance") and reason in n
               for n in r.notes)
    assert not any(m.name.startswith(PREFIX) for m in r.failed)


def test_a_twin_with_backlash_gives_no_balance(short_log) -> None:
    params = logged_params().replace({"actuation.backlash_rw_deg": 0.5})
    r = replay(short_log, "plant", params, max_windows=2)
    assert not _balance(r)
    assert "rigid gearbox" in r.to_json()["rw_balance"]["reason"]


def test_a_nan_estimate_fails_its_gate() -> None:
    fit = WheelBalance(math.nan, 0.1, np.full((2, 2), math.nan), 0.01, 0.1, 5, 2.5,
                       math.nan, 1e-3)
    th = Thresholds().smoothed_profile()
    gated = [m for m in metrics_of(fit, th) if m.threshold is not None]
    assert gated and not any(m.passed for m in gated)


@pytest.mark.parametrize(("value", "se", "expected"), [
    (5.0, 1.0, 5.0 - 1.959964), (-5.0, 1.0, -5.0 + 1.959964), (1.0, 1.0, 0.0),
    (0.0, 0.0, 0.0), (math.nan, 1.0, math.nan)])
def test_gap_is_the_distance_outside_the_interval(value, se, expected) -> None:
    got = gap(value, se)
    assert (math.isnan(got) and math.isnan(expected)) or got == pytest.approx(expected)
