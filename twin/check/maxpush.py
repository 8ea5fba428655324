"""The largest push the robot rejects, by bisection on the impulses' magnitude.

A scenario file gives the push's shape (kind, start, duration, direction, height; the
shipped ``paper_fig7_diagonal_push.toml``: two diagonal 50 ms pushes at the reaction
wheel's height); every impulse of the file gets the same trial magnitude M [N, or N m
for torques]. M is *rejected* when every seed's run balances for the scenario's whole
duration (``balanced`` = 1: no |roll| or |pitch| beyond ``run.fall_angle_deg``).

The search assumes that a harder push is never easier to reject (one threshold between
rejected and falling), and keeps two measured magnitudes: ``rejected`` (every seed
balanced) and ``falls`` (some seed fell), starting from the bounds of the search. While
``falls - rejected > resolution`` it runs the midpoint. The answer is ``rejected``, within
``resolution`` below the threshold; ``ceil(log2((high - low) / resolution))`` rounds after
the two bounds. All controller × sensor cases advance together, one round being one
batch of runs on the backend.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.check.settings import DEFAULT_HIGH, DEFAULT_LOW, DEFAULT_RESOLUTION
from twin.params import load_params
from twin.scenario import load_scenario
from twin.study.backends import Backend, InlineBackend
from twin.study.spec import RunSpec


class PushSearchError(ValueError):
    """Bad search settings or a scenario without impulses (the CLI exits 2)."""


@dataclass(frozen=True)
class PushCase:
    """One search result: controller, sensors, the bracket, and what it cost."""

    controller: str
    sensors: str
    rejected: float | None
    """Largest magnitude measured as rejected by every seed; None if even ``low`` falls."""
    falls: float | None
    """Smallest magnitude measured to make a seed fall; None if even ``high`` is rejected."""
    runs: int
    unit: str = "N"
    """Unit of the magnitudes: "N" for force impulses, "N m" for torques."""

    def as_json(self) -> dict[str, Any]:
        """Plain JSON of the result."""
        return {"controller": self.controller, "sensors": self.sensors,
                "rejected": self.rejected, "falls": self.falls, "unit": self.unit,
                "runs": self.runs}


def rounds_needed(low: float, high: float, resolution: float) -> int:
    """Bisection rounds after the two bounds: ceil(log2((high − low) / resolution))."""
    return max(0, math.ceil(math.log2((high - low) / resolution) - 1e-12))


def largest_rejected_push(scenario: str | Path, cases: Sequence[tuple[str, str]], *,
                          low: float = DEFAULT_LOW, high: float = DEFAULT_HIGH,
                          resolution: float = DEFAULT_RESOLUTION,
                          seeds: Sequence[int] = (0, 1, 2, 3),
                          params_file: str | Path | None = None,
                          backend: Backend | None = None,
                          on_round: Callable[[int, int, int], None] | None = None
                          ) -> list[PushCase]:
    """Bisect the largest rejected push magnitude for each (controller, sensors) case.

    Parameters
    ----------
    scenario : path
        Scenario file whose impulses give the push's shape and the run's duration.
    cases : sequence of (controller, sensors)
        What to search for.
    low, high : float
        Search bounds [N or N m], ``0 <= low < high``.
    resolution : float
        Stop when the bracket is this narrow [N or N m], > 0.
    seeds : sequence of int
        Run seeds; a magnitude is rejected when all of them balance.
    params_file : path, optional
        Parameter file of every run.
    backend : Backend, optional
        Where the runs execute; default this process.
    on_round : callable, optional
        Called as ``on_round(round, rounds, runs)`` before each batch (progress).

    Raises
    ------
    PushSearchError
        Bad bounds or resolution, no seeds, or a scenario without impulses.
    twin.params.ParameterError
        The scenario or parameter file is wrong.
    """
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low < high):
        raise PushSearchError(f"--push-range: expected 0 <= LOW < HIGH, got {low:g} {high:g}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise PushSearchError(f"--push-resolution: expected > 0, got {resolution:g}")
    if not seeds:
        raise PushSearchError("--seeds: expected at least one seed")
    path = Path(scenario).resolve()
    sc = load_scenario(path)
    if not sc.impulses:
        raise PushSearchError(f"{scenario}: the scenario has no [[impulse]] to scale")
    load_params(params_file)
    seconds = sc.duration if sc.duration is not None else 5.0
    backend = backend or InlineBackend()
    params = None if params_file is None else str(Path(params_file).resolve())
    rejected: dict[int, float | None] = {}
    falls: dict[int, float | None] = {}
    runs_of = dict.fromkeys(range(len(cases)), 0)

    def batch(trials: dict[int, float]) -> dict[int, bool]:
        specs = []
        for i, magnitude in trials.items():
            controller, sensors = cases[i]
            settings = {"seconds": float(seconds), "controller": controller,
                        "sensors": sensors, "scenario": str(path),
                        "impulse_magnitude": float(magnitude)}
            for j, seed in enumerate(seeds):
                specs.append(RunSpec(run_id=len(specs), point_id=i, seed_index=j, seed=seed,
                                     label=f"{controller} {sensors} {magnitude:g}",
                                     values={}, overrides={}, settings=settings,
                                     params_file=params))
        ok = dict.fromkeys(trials, True)
        for rec in backend.map(specs):
            i = specs[int(rec["run_id"])].point_id
            runs_of[i] += 1
            ok[i] = ok[i] and rec["status"] == "ok" and rec["balanced"] == 1.0
        return ok

    total = 2 + rounds_needed(low, high, resolution)
    if on_round:
        on_round(1, total, len(cases) * len(seeds))
    for i, ok in batch(dict.fromkeys(range(len(cases)), low)).items():
        rejected[i], falls[i] = (low, None) if ok else (None, low)
    up = {i: high for i in range(len(cases)) if rejected[i] is not None}
    if up:
        if on_round:
            on_round(2, total, len(up) * len(seeds))
        for i, ok in batch(up).items():
            if ok:
                rejected[i] = high
            else:
                falls[i] = high
    n = 2
    while True:
        open_cases = {i: (rejected[i] + falls[i]) / 2 for i in range(len(cases))
                      if rejected[i] is not None and falls[i] is not None
                      and falls[i] - rejected[i] > resolution}  # type: ignore[operator]
        if not open_cases:
            break
        n += 1
        if on_round:
            on_round(n, total, len(open_cases) * len(seeds))
        for i, ok in batch(open_cases).items():
            if ok:
                rejected[i] = open_cases[i]
            else:
                falls[i] = open_cases[i]
    kinds = {i.kind for i in sc.impulses}
    unit = {"force": "N", "torque": "N m"}[kinds.pop()] if len(kinds) == 1 else "N or N m"
    return [PushCase(c, s, rejected[i], falls[i], runs_of[i], unit)
            for i, (c, s) in enumerate(cases)]
