"""The offline reference smoother (telemetry/replay/reference.py) on twin logs whose truth
the test knows.

Expected values: the goal is the rebuilt roll and pitch within 0.1° RMS of the truth.
The rates cannot beat the gyro they come from by much (its white noise and its ±3 %
scale error are not modelled), so the bound for them is the calibrated raw gyro's own
error against the truth: the smoother must not make the rates worse than the sensor.
Wheel speeds: at most the error of the encoder central differences the older reference
used. The population figures (more seeds, a changed robot) are in
docs/replay.md from ``benchmarks/smoother_accuracy.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from telemetry.cli import main
from telemetry.replay import from_table, replay
from telemetry.replay.calibration import twin_calibration
from telemetry.replay.rebuild import gyro_body_rates
from telemetry.replay.reference import (
    ReferenceUnavailable,
    replay_reference,
    smooth_reference,
)
from twin import runlog
from twin.loop import simulate
from twin.params import Params
from twin.scenario import Initial, Scenario, load_scenario

P = Params()
ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples/logs/perturbed-rw-inertia.journal"
GOAL_DEG = 0.1
"""The goal: the rebuilt angles within 0.1° RMS of the truth."""


def _release() -> Scenario:
    return Scenario(initial=Initial(roll=math.radians(-4.0), pitch=math.radians(3.0)))


@pytest.fixture(scope="module")
def release_log():
    return simulate(P, seconds=4.0, seed=1, scenario=_release()).rows, twin_calibration(P, 1)


@pytest.fixture(scope="module")
def push_log():
    push = load_scenario(ROOT / "examples/scenarios/paper_fig7_diagonal_push.toml")
    return simulate(P, seconds=4.0, seed=2, scenario=push).rows, twin_calibration(P, 2)


def _rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err**2)))


def _gyro_error(rows: np.ndarray, calibration) -> np.ndarray:
    """RMS error [rad/s] of the calibrated raw gyro (x, y) against the true rates."""
    rates = gyro_body_rates(rows, P) - calibration.gyro_offset
    true = np.column_stack([rows["true_roll_rate"], rows["true_pitch_rate"]])
    return np.sqrt(np.mean((rates - true) ** 2, axis=0))


@pytest.mark.parametrize("case", ["release_log", "push_log"])
def test_smoothed_state_against_the_truth(case, request):
    rows, cal = request.getfixturevalue(case)
    ref = smooth_reference(rows, P, cal)
    true, est = runlog.states(rows, "true"), runlog.states(rows, "est")
    idx = runlog.STATE_NAMES.index
    for angle in ("roll", "pitch"):
        err = _rms(ref.states[:, idx(angle)] - true[:, idx(angle)])
        assert math.degrees(err) < GOAL_DEG, angle
        assert err < _rms(est[:, idx(angle)] - true[:, idx(angle)]), angle
    gyro = _gyro_error(rows, cal)
    for rate, floor in zip(("roll_rate", "pitch_rate"), gyro, strict=True):
        assert _rms(ref.states[:, idx(rate)] - true[:, idx(rate)]) <= floor, rate
    measured = replay_reference(rows, P, "measured", cal).states
    for speed in ("rw_speed", "wheel_speed"):
        j = idx(speed)
        assert _rms(ref.states[:, j] - true[:, j]) < _rms(measured[:, j] - true[:, j]), speed


def test_segments_smoothed_apart(release_log):
    # rows 150-159 lost: two segments, each smoothed on its own, still within the goal
    rows, cal = release_log
    cut = np.concatenate([rows[:150], rows[160:]])
    ref = smooth_reference(cut, P, cal)
    assert [(s.start, s.stop) for s in ref.segments] == [(0, 150), (150, len(cut))]
    assert np.all(np.isfinite(ref.states))
    j = runlog.STATE_NAMES.index("roll")
    assert math.degrees(_rms(ref.states[:, j] - cut["true_roll"])) < GOAL_DEG


def test_without_encoder_counts(release_log):
    # a log whose encoder columns never change (not logged): the model and the duties
    # carry the wheels; the angles stay within the goal, the wheel speeds still beat the
    # onboard estimate's (which needs the encoders)
    rows, cal = release_log
    blind = rows.copy()
    blind["enc_rw"], blind["enc_wheel"] = 0, 0
    ref = smooth_reference(blind, P, cal)
    true, est = runlog.states(rows, "true"), runlog.states(rows, "est")
    for name in ("roll", "pitch"):
        j = runlog.STATE_NAMES.index(name)
        assert math.degrees(_rms(ref.states[:, j] - true[:, j])) < GOAL_DEG
    for name in ("rw_speed", "wheel_speed"):
        j = runlog.STATE_NAMES.index(name)
        assert _rms(ref.states[:, j] - true[:, j]) < _rms(est[:, j] - true[:, j])


def test_plant_prediction_from_the_smoothed_state(release_log):
    # the issue: restarted from the onboard estimate, the 50 ms roll prediction was off by
    # about the estimate's own error at the window start; from the smoothed state the
    # start error is gone, and the 50 ms error against the truth within the goal
    from telemetry.replay import plant

    rows, cal = release_log
    true = runlog.states(rows, "true")
    steps = plant.horizon_steps((50,), P.timing.control_dt_us)[0]
    j = runlog.STATE_NAMES.index("roll")
    err = {}
    for choice in ("est", "smoothed"):
        ref = replay_reference(rows, P, choice, cal)
        pred = plant.predict(rows, P, reference=(ref.states, ref.kind))
        err[choice] = _rms(pred.predicted[:, steps, j] - true[pred.starts + steps, j])
    assert math.degrees(err["smoothed"]) < GOAL_DEG
    assert err["smoothed"] < err["est"] / 2


def test_reference_choice(release_log):
    rows, cal = release_log
    assert replay_reference(rows, P, "auto", cal).kind == "true"
    field = rows.copy()
    for s in runlog.STATE_NAMES:
        field[f"true_{s}"] = np.nan
    auto = replay_reference(field, P, "auto", cal)
    assert auto.kind == "smoothed" and auto.smoothed is not None
    assert replay_reference(field, P, "measured", cal).kind == "measured"
    assert replay_reference(rows, P, "measured", cal).kind == "measured"
    with pytest.raises(ReferenceUnavailable, match="no true state"):
        replay_reference(field, P, "true", cal)
    with pytest.raises(ReferenceUnavailable, match="reference: expected one of"):
        replay_reference(field, P, "kalman", cal)
    truth_only = simulate(P, seconds=0.5, seed=1, sensors="truth").rows
    assert replay_reference(truth_only, P, "auto").kind == "true"
    with pytest.raises(ReferenceUnavailable, match="no raw IMU readings"):
        replay_reference(truth_only, P, "smoothed")


def test_replay_reports_estimate_against_smoothed(release_log):
    rows, cal = release_log
    r = replay(from_table(rows, calibration=cal), "plant", P, max_windows=3)
    est = runlog.states(rows, "est")
    ref = smooth_reference(rows, P, cal)
    m = r.metric("reference.est_vs_smoothed.roll.rms")
    assert m.threshold is None and m.unit == "rad"  # reported, not gated
    j = runlog.STATE_NAMES.index("roll")
    assert m.value == pytest.approx(_rms(est[:, j] - ref.states[:, j]), rel=1e-12)
    # a log with the truth also says how far the smoothed state is from it
    assert math.degrees(r.metric("reference.smoothed_vs_true.roll.rms").value) < GOAL_DEG


def test_cli_forced_reference_the_log_lacks(tmp_path, capsys):
    code = main(["replay", str(EXAMPLE), "--mode", "plant", "--out", str(tmp_path / "r"),
                 "--reference", "true"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "no true state" in err
