"""The threshold-calibration script, small: two logs per kind and set, 3 s each.

The full run (``python -m telemetry.replay.calibrate -n 25``) is what docs/replay.md
quotes; this checks that the procedure holds its own promises on any population.
"""

from __future__ import annotations

import math

from telemetry.replay import calibrate
from telemetry.replay.metrics import Thresholds


def test_small_population_runs_and_keeps_its_promises(capsys) -> None:
    out = calibrate.calibrate(2, 3.0, progress=lambda s: None)
    gates = [calibrate.Gate(g["name"], g["threshold"], g["op"] == ">=", math.nan)
             for g in out["gates"]]
    pops = out["populations"]
    assert len(pops["calibration"]["nominal"]) == 2 and len(pops["held_out"]["changed"]) == 2
    # by construction every nominal calibration log passes every chosen gate
    assert out["calibration"]["false_alarm"] == 0.0
    assert all(0.0 <= out[k][r] <= 1.0 for k in ("calibration", "held_out")
               for r in ("false_alarm", "detection"))
    assert all(g.name in calibrate.CANDIDATES for g in gates)
    assert len(gates) <= calibrate.MAX_GATES
    # the profile it proposes gates exactly the chosen metrics, loosened only by rounding
    defaults = {k: v for k, v in Thresholds().defaults.items() if k not in out["profile"]}
    prof = Thresholds({**defaults, **out["profile"]})  # the profile after the defaults
    for g in gates:
        thr = prof.lookup(g.name)
        assert thr is not None
        assert (thr <= g.threshold) if g.at_least else (thr >= g.threshold)
    assert prof.lookup("sensors.gyro_x.fit_pct") is None
    # the same choice and rates from the dumped values (--populations), without replaying
    again = calibrate.calibrate(0, 3.0, populations=pops)
    assert again["gates"] == out["gates"] and again["n"] == 2
    for key in ("calibration", "held_out"):
        assert [again[key][r] for r in ("false_alarm", "detection")] == [
            out[key][r] for r in ("false_alarm", "detection")]


def test_cli_prints_the_profile_and_rates(capsys) -> None:
    assert calibrate.main(["-n", "1", "--seconds", "2"]) == 0
    out = capsys.readouterr()
    assert "SMOOTHED_PLANT_THRESHOLDS = {" in out.out  # the default reference
    assert "held_out: false alarms" in out.out
    assert "calibrate: nominal 1/1" in out.err


def test_the_balance_is_a_candidate() -> None:
    # its estimate is; the distance outside its interval is reported only (the module's
    # CANDIDATES docstring says why)
    assert "plant.rw_balance.inertia_pct" in calibrate.CANDIDATES
    assert "plant.rw_balance.inertia_gap_pct" not in calibrate.CANDIDATES


def test_a_log_without_a_gated_metric_is_judged_as_replay_judges_it() -> None:
    gate = calibrate.Gate("plant.rw_balance.inertia_gap_pct", 2.0, False, math.nan)
    assert not gate.fails_log({})  # absent (replay: no metric and a note): not gated
    assert gate.fails_log({gate.name: math.nan})  # a NaN never passes
    assert gate.fails_log({gate.name: -2.5}) and not gate.fails_log({gate.name: 1.9})
    r = calibrate.rates([gate], [{}, {gate.name: 1.0}], [{gate.name: 5.0}, {}])
    assert r["false_alarm"] == 0.0 and r["detection"] == 0.5
    assert r["without_a_gated_metric"] == 2


def test_ties_go_to_the_gate_changed_robots_clear_farthest() -> None:
    # both thresholds are 1 + 0.25 * 1 = 1.25 and both catch every changed log; "b"'s
    # nearest changed value is 3.75 nominal spreads beyond it, "a"'s 0.75
    nominal = [{"a": 0.0, "b": 0.0}, {"a": 1.0, "b": -1.0}]
    changed = [{"a": 2.0, "b": 5.0}, {"a": 3.0, "b": 6.0}]
    gates = calibrate.choose_gates(nominal, changed, ["a", "b"])
    assert [(g.name, g.threshold) for g in gates] == [("b", 1.25)]
    # a metric some nominal log lacks is placed from the logs that have it; a changed
    # log without it is not caught
    gates = calibrate.choose_gates([{"a": 1.0}, {}], [{"a": 3.0}, {}], ["a"])
    assert gates[0].threshold == 1.0 and gates[0].detection == 0.5
