"""The fit-gate calibration script, small: one log per kind and set, 4 s, 10 windows.

The full run (``python -m telemetry.replay.calibrate_fit -n 20``) is what docs/replay.md
quotes; this checks that the procedure holds its own promises on any population.
"""

from __future__ import annotations

import math

from telemetry.replay import calibrate, calibrate_fit, firmware_example


def test_small_population_keeps_its_promises_for_each_gate_set() -> None:
    out = calibrate_fit.calibrate(1, 4.0, windows=10, progress=lambda s: None)
    pops = out["populations"]
    for kind in ("nominal", "changed"):
        for m in (*pops["calibration"][kind], *pops["held_out"][kind]):
            # each log carries both fit ratios (NaN only when the fit refused the log)
            assert set(calibrate_fit.FIT_CANDIDATES) <= set(m)
    # the changed robot's true ratios: its build spread times its change
    # (firmware_example.BUILD_SPREAD and CHANGE), exactly
    spread, change = firmware_example.BUILD_SPREAD, firmware_example.CHANGE
    for m in (pops["calibration"]["changed"][0], pops["held_out"]["changed"][0]):
        for name, key in (("robot.rw_inertia", "reaction_wheel"),
                          ("motor_wheel.viscous_friction", "wheel_friction")):
            low, high = change[key]
            ratio = m[f"truth.{name}"]
            assert (1 - spread[name]) * (1 + low) <= ratio <= (1 + spread[name]) * (1 + high)
    allowed = {"truth": set(calibrate_fit.TRUTH_CANDIDATES),
               "fit": set(calibrate_fit.FIT_CANDIDATES), "plant": set(calibrate.CANDIDATES),
               "combined": set(calibrate_fit.FIT_CANDIDATES) | set(calibrate.CANDIDATES)}
    for label, names in allowed.items():
        r = out[label]
        # by construction every nominal calibration log passes every chosen gate
        assert r["calibration"]["false_alarm"] == 0.0
        assert all(g["name"] in names for g in r["gates"])
        assert len(r["gates"]) <= calibrate.MAX_GATES
        # the fit gates are one-sided upper bounds on a ratio to nominal
        assert all(g["op"] == "<=|x|" for g in r["gates"] if g["name"].startswith("fit."))
        assert all(0.0 <= r[s][k] <= 1.0 for s in ("calibration", "held_out")
                   for k in ("false_alarm", "detection"))


def test_a_refused_fit_fails_the_gate() -> None:
    # NaN (a refused fit) is never a pass: the same rule as the plant gates
    gate = calibrate.Gate("fit.robot.rw_inertia", 1.1, False, math.nan)
    assert gate.fails(math.nan) and gate.fails(1.2) and not gate.fails(1.05)


def test_cli_prints_the_rates(capsys) -> None:
    assert calibrate_fit.main(["-n", "1", "--seconds", "3", "--windows", "6",
                               "--no-plant"]) == 0
    out = capsys.readouterr()
    assert "fit gates:" in out.out and "held_out: false alarms" in out.out
    assert "plant gates:" not in out.out
    assert "calibrate_fit: nominal 1/1" in out.err
