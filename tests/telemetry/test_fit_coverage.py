"""The coverage script's small version: a population of two short simulated logs.

The coverage figure itself (docs/fitting.md) comes from the full run of
``python -m telemetry.fit_coverage``; two logs cannot measure a 95 % rate, so this test
checks what the figure rests on: the robots really differ from Table I in the free
parameters and in the held ones, consistently (J_br follows J_r), every log is fitted
by the default method (which parameter by which method), a hit is an interval holding
the robot's true value, and the counts add up to the per-log hits.
"""

from __future__ import annotations

from telemetry import fit_coverage
from telemetry.fit import DEFAULT_FREE
from twin.params import Params


def test_population_robots_are_changed_and_consistent():
    nominal = Params()
    for i in range(3):
        robot = fit_coverage.robot_of(i, seed=1)
        p = nominal.replace(robot)  # valid (triangle inequality included)
        flat = nominal.flat()
        for name in DEFAULT_FREE:
            assert robot[name] != flat[name]
            assert abs(robot[name] / flat[name] - 1) <= fit_coverage.CHANGES[name] + 0.25 + 1e-9
        assert robot["robot.body_mass"] != flat["robot.body_mass"]  # held parts spread too
        # the body's own pitch moment is the drawn body's, not moved by the J_r change
        assert p.robot.body_pitch_inertia > 0


def test_small_population_runs_and_counts_add_up():
    rows: dict[int, dict] = {}
    cov = fit_coverage.run(logs=2, seconds=5.0, windows=8, seed=1,
                           on_log=lambda i, row, _: rows.__setitem__(i, row))
    assert cov.logs == 2 and not cov.failed and not cov.fallbacks
    assert sorted(rows) == [0, 1]
    doc = cov.to_json()
    for name in DEFAULT_FREE:
        hits = 0
        for row in rows.values():
            r = row[name]
            low, high = r["ci95"]
            assert low < r["value"] < high
            assert r["covered"] == (low <= r["truth"] <= high)
            hits += r["covered"]
        # the counts are the per-log hits, and the fraction is of all logs
        assert cov.covered[name] == hits
        assert doc["params"][name]["coverage"] == cov.fraction(name) == hits / 2
        assert len(cov.rel_errors[name]) == 2
        # error over stated standard error, per log, from the same estimate
        for z, row in zip(cov.z_scores[name], rows.values(), strict=True):
            assert (z > 0) == (row[name]["value"] > row[name]["truth"])
        low, high = doc["params"][name]["coverage_ci95"]  # Clopper-Pearson, n = 2
        assert 0.0 <= low <= cov.fraction(name) <= high <= 1.0 and high - low > 0.5
    # the default method: the reaction wheel's two from its momentum balance, the
    # wheel's friction from the prediction fit
    assert cov.methods == {"robot.rw_inertia": {"balance": 2},
                           "motor_rw.viscous_friction": {"balance": 2},
                           "motor_wheel.viscous_friction": {"prediction": 2}}
    # no estimate is far outside its interval: 1.5 half-widths is 2.9 standard errors
    # of the balance's normal interval and 3.9 of the prediction fit's Student t one (5
    # degrees of freedom); six estimates all inside that, if the intervals are honest,
    # fail together less than 2 % of the time (on 5 s logs without the push at 8 s the
    # balance's J_r interval is some ±40 % wide: little to see before the push)
    for row in rows.values():
        for name, r in row.items():
            half = r["ci95"][1] - r["value"]
            assert abs(r["value"] - r["truth"]) < 1.5 * half, (name, r)


def test_ranges_run_apart_merge_into_one_report(tmp_path, capsys):
    """``--first``/``--dump`` ranges and ``--merge``: the counts and errors add up."""
    import dataclasses
    import json

    a = fit_coverage.Coverage(2, {"p": 1}, {"p": [0.01, -0.03]}, {"p": [0.02, 0.02]},
                              [], {"p": {"balance": 2}}, [])
    b = fit_coverage.Coverage(2, {"p": 2}, {"p": [0.0, 0.02]}, {"p": [0.04, 0.04]},
                              ["log 3: refused"], {"p": {"balance": 1}}, ["log 2: fell"])
    m = a.merged(b)
    assert m.logs == 4 and m.fraction("p") == 0.75
    assert m.rel_errors["p"] == [0.01, -0.03, 0.0, 0.02]
    assert m.methods == {"p": {"balance": 3}} and m.failed == ["log 3: refused"]
    paths = []
    for k, cov in enumerate((a, b)):
        paths.append(tmp_path / f"{k}.json")
        paths[-1].write_text(json.dumps(dataclasses.asdict(cov)))
    assert fit_coverage.main(["--merge", *map(str, paths), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["logs"] == 4 and doc["params"]["p"]["coverage"] == 0.75
    assert doc["params"]["p"]["median_abs_rel_error"] == 0.015  # of 0.01 0.03 0.0 0.02
    assert doc["fallbacks"] == ["log 2: fell"]
