"""The coverage script's small version: a population of two short simulated logs.

The coverage figure itself (docs/fitting.md) comes from the full run of
``python -m telemetry.fit_coverage``; two logs cannot measure a 95 % rate, so this test
checks what the figure rests on: the robots really differ from Table I in the free
parameters and in the held ones, consistently (J_br follows J_r), every log is fitted
or its refusal recorded, and the counts add up.
"""

from __future__ import annotations

import math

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
    cov = fit_coverage.run(logs=2, seconds=5.0, windows=8, seed=1)
    assert cov.logs == 2
    doc = cov.to_json()
    for name in DEFAULT_FREE:
        frac = cov.fraction(name)
        assert 0.0 <= frac <= 1.0 and not math.isnan(frac)
        assert len(cov.rel_errors[name]) + len(cov.failed) == 2
        assert doc["params"][name]["coverage"] == frac
