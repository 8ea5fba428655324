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


def test_cli_prints_the_profile_and_rates(capsys) -> None:
    assert calibrate.main(["-n", "1", "--seconds", "2"]) == 0
    out = capsys.readouterr()
    assert "SMOOTHED_PLANT_THRESHOLDS = {" in out.out  # the default reference
    assert "held_out: false alarms" in out.out
    assert "calibrate: nominal 1/1" in out.err
