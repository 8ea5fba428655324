"""Run scenario files' expectations on the study backends and judge every bound.

:func:`collect` reads the files (a folder stands for its ``*.toml`` files), :func:`run_check`
runs every scenario with each of its seeds as one batch of study runs
(:func:`twin.study.execute.run_one` on any :mod:`twin.study.backends` backend, so the
figures are the study's, computed once by :func:`twin.study.runmetrics.run_metrics`) and
judges each bound (:mod:`twin.check.expect`), against a baseline when one is given.

Baseline: the ``check.json`` a previous check wrote. An expectation regresses when its
judged value is worse than the baseline's by more than ``margin`` × the bound's size
(:attr:`Bound.scale`: the limit's magnitude, a two-sided bound's width, a target's
tolerance), "worse" meaning towards breaking the bound (a larger :meth:`Bound.excess`).
It then fails even if the bound still holds. An expectation the baseline does not have,
or whose baseline value is NaN, is judged on its bound alone.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twin.check.expect import Bound, Expectations, ExpectError, parse_expect
from twin.check.settings import DEFAULT_MARGIN, RESULTS
from twin.params import ParameterError, load_params
from twin.scenario import Scenario, load_scenario
from twin.study.backends import Backend, InlineBackend
from twin.study.runmetrics import METRICS
from twin.study.spec import RunSpec

if TYPE_CHECKING:
    from twin.study.runner import ProgressSink


class CheckError(ParameterError):
    """Bad input to a check: a missing path, no expectations, an unreadable baseline."""


@dataclass(frozen=True)
class CheckCase:
    """One scenario file with its expectations and the run they are about."""

    path: Path
    scenario: Scenario
    expect: Expectations
    controller: str
    sensors: str
    seconds: float


@dataclass(frozen=True)
class Outcome:
    """One scenario × bound: the seeds' values and the verdict.

    ``status`` is ``"pass"``, ``"fail"`` (the bound broken), ``"regression"`` (the bound
    holds but the value is worse than the baseline's beyond the margin) or ``"error"``
    (the bound broken and runs failed: a simulation error, not a measured value).
    """

    scenario: str
    file: str
    bound: Bound
    seeds: tuple[int, ...]
    values: tuple[float, ...]
    measured: float
    passing: int
    needed: int
    status: str
    errors: tuple[str, ...] = ()
    baseline: float | None = None
    allowed: float | None = None

    @property
    def ok(self) -> bool:
        """Whether this expectation holds (bound and baseline)."""
        return self.status == "pass"

    def message(self) -> str:
        """Measured against bound (and baseline), e.g. ``1.41 <= 2 (4/4 seeds)``."""
        broken = self.status in ("fail", "error")
        text = (f"{_num(self.measured)} {'NOT ' if broken else ''}{self.bound.describe()} "
                f"({self.passing}/{len(self.seeds)} seeds meet it, {self.needed} needed)")
        if self.baseline is not None:
            text += f", baseline {_num(self.baseline)}"
            if self.status == "regression":
                text += f": worse by more than the allowed {self.allowed:g}"
        if self.errors:
            text += f"; run failed: {self.errors[0]}"
        return text

    def as_json(self) -> dict[str, Any]:
        """The outcome as plain JSON (NaN as null)."""
        b = self.bound
        return {
            "scenario": self.scenario, "file": self.file, "metric": b.metric,
            "bound": b.describe(), "min": b.low, "max": b.high, "value": b.value,
            "tol": b.tol, "fraction": b.fraction, "seeds": list(self.seeds),
            "values": [_json_num(v) for v in self.values],
            "measured": _json_num(self.measured), "passing": self.passing,
            "needed": self.needed, "status": self.status, "errors": list(self.errors),
            "baseline": self.baseline, "allowed": self.allowed, "message": self.message(),
        }


@dataclass(frozen=True)
class CheckResult:
    """Every outcome of a check, its runs' records and its wall time [s]."""

    cases: tuple[CheckCase, ...]
    outcomes: tuple[Outcome, ...]
    records: tuple[dict[str, Any], ...]
    seconds: float
    skipped: tuple[Path, ...] = field(default=())
    started: str = ""
    """When the check started, ISO 8601 UTC to the second (``2026-01-31T12:00:00``)."""

    @property
    def failed_runs(self) -> int:
        """Runs that raised instead of finishing (a simulation error)."""
        return sum(r["status"] == "failed" for r in self.records)

    @property
    def ok(self) -> bool:
        """Whether every expectation holds."""
        return all(o.ok for o in self.outcomes)

    def as_json(self) -> dict[str, Any]:
        """The ``--json`` output and the ``check.json`` file (a later baseline)."""
        return {
            "ok": self.ok, "started": self.started, "expectations": len(self.outcomes),
            "failed": sum(not o.ok for o in self.outcomes), "runs": len(self.records),
            "failed_runs": self.failed_runs, "seconds": round(self.seconds, 3),
            "skipped": [str(p) for p in self.skipped],
            "outcomes": [o.as_json() for o in self.outcomes],
            "records": [{k: _json_num(v) if isinstance(v, float) else v
                         for k, v in r.items()} for r in self.records],
        }


def _num(v: float) -> str:
    return "NaN" if math.isnan(v) else f"{v:.4g}"


def _json_num(v: float) -> float | None:
    return None if math.isnan(v) else v


def scenario_files(paths: Iterable[str | Path]) -> list[Path]:
    """The files ``paths`` name: each file itself, each folder's ``*.toml`` sorted by name.

    Raises
    ------
    CheckError
        A path does not exist, or a folder holds no ``*.toml`` file.
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.toml"))
            if not found:
                raise CheckError(f"{p}: no *.toml scenario files in this folder")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise CheckError(f"{p}: no such file or folder")
    return files


def collect(paths: Iterable[str | Path], *, controller: str = "lqr", sensors: str = "gy86",
            seconds: float = 10.0) -> tuple[list[CheckCase], list[Path]]:
    """The cases of ``paths`` and the files among them without an ``[expect]`` table.

    ``controller``, ``sensors`` and ``seconds`` apply where a file does not say (its
    ``[expect]`` controller and sensors, its ``duration``).

    Raises
    ------
    twin.scenario.ScenarioError, ExpectError
        A file is not a valid scenario or its ``[expect]`` table is wrong (one line
        naming the file and the field).
    CheckError
        No path, or no expectation in any of the files.
    """
    if not (math.isfinite(seconds) and seconds > 0):
        raise CheckError(f"--seconds: expected a positive number of seconds, got {seconds!r}")
    cases, skipped = [], []
    files = scenario_files(paths)
    if not files:
        raise CheckError("no scenario files given")
    names: dict[str, Path] = {}
    for path in files:
        scenario = load_scenario(path)
        if not scenario.expect:
            skipped.append(path)
            continue
        try:
            expect = parse_expect(scenario.expect)
        except ExpectError as exc:
            raise ExpectError(f"{path}: {exc}") from None
        if not expect.bounds:
            skipped.append(path)
            continue
        if scenario.name in names:
            raise CheckError(f"{path}: scenario name {scenario.name!r} is also the name of "
                             f"{names[scenario.name]} (names key the reports)")
        names[scenario.name] = path
        cases.append(CheckCase(
            path=path, scenario=scenario, expect=expect,
            controller=expect.controller or controller, sensors=expect.sensors or sensors,
            seconds=scenario.duration if scenario.duration is not None else seconds))
    if not cases:
        raise CheckError("no [expect] table with a bound in " + ", ".join(map(str, files)))
    return cases, skipped


def case_runs(cases: Sequence[CheckCase], params_file: str | Path | None = None
              ) -> list[RunSpec]:
    """Every run of the cases, as study runs: one per case and seed, point id = case."""
    runs = []
    for i, case in enumerate(cases):
        settings = {"seconds": float(case.seconds), "controller": case.controller,
                    "sensors": case.sensors, "scenario": str(case.path.resolve())}
        for j, seed in enumerate(case.expect.seeds):
            runs.append(RunSpec(
                run_id=len(runs), point_id=i, seed_index=j, seed=seed,
                label=case.scenario.name, values={}, overrides={}, settings=settings,
                params_file=None if params_file is None else str(Path(params_file).resolve()),
            ))
    return runs


def read_baseline(folder: str | Path) -> dict[tuple[str, str], float | None]:
    """A previous check's judged values by (scenario name, metric) from ``folder/check.json``.

    Raises
    ------
    CheckError
        The file is missing or not a check's results.
    """
    path = Path(folder) / RESULTS
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return {(o["scenario"], o["metric"]): o["measured"] for o in data["outcomes"]}
    except OSError as exc:
        raise CheckError(f"--baseline: cannot read {path} ({exc.strerror or exc})") from None
    except (ValueError, KeyError, TypeError):
        raise CheckError(f"--baseline: {path} is not the {RESULTS} of a twin check") from None


def judge(case: CheckCase, bound: Bound, records: Sequence[Mapping[str, Any]],
          baseline: Mapping[tuple[str, str], float | None] | None = None,
          margin: float = DEFAULT_MARGIN) -> Outcome:
    """The outcome of one bound over the case's run records (one per seed, seed order)."""
    values = tuple(float(r[bound.metric]) for r in records)
    errors = tuple(r["error"] for r in records if r["status"] == "failed")
    needed = bound.needed(len(values))
    ranked = sorted(values, key=bound.excess)
    measured = ranked[needed - 1]
    passing = sum(bound.holds(v) for v in values)
    status = "pass" if passing >= needed else ("error" if errors else "fail")
    base = baseline.get((case.scenario.name, bound.metric)) if baseline else None
    allowed = None
    if base is not None and status == "pass":  # a broken bound fails on its own
        allowed = margin * bound.scale
        if bound.excess(measured) - bound.excess(base) > allowed:
            status = "regression"
    return Outcome(case.scenario.name, str(case.path), bound, case.expect.seeds, values,
                   measured, passing, needed, status, errors, base, allowed)


def run_check(cases: Sequence[CheckCase], *, params_file: str | Path | None = None,
              backend: Backend | None = None, baseline: str | Path | None = None,
              margin: float = DEFAULT_MARGIN, progress: ProgressSink | None = None,
              skipped: Sequence[Path] = ()) -> CheckResult:
    """Run every case with its seeds and judge its bounds.

    Parameters
    ----------
    cases : sequence of CheckCase
        From :func:`collect`.
    params_file : path, optional
        Parameter file every run uses (``--params``).
    backend : Backend, optional
        Where the runs execute (:func:`twin.study.make_backend`); default this process.
    baseline : path, optional
        A folder holding a previous check's ``check.json``.
    margin : float
        Allowed worsening against the baseline, as a fraction of each bound's size.
    progress : twin.study.runner.ProgressSink, optional
        Told the total, then every finished run.
    skipped : sequence of Path
        Files without expectations, reported as such.

    Raises
    ------
    twin.params.ParameterError
        The parameter file is wrong (checked before any run).
    CheckError
        The baseline cannot be read, or the margin is negative.
    """
    start = time.perf_counter()
    started = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S")
    if not (margin >= 0 and math.isfinite(margin)):
        raise CheckError(f"--margin: expected a fraction >= 0, got {margin!r}")
    load_params(params_file)  # a bad file fails here, once, not in every run
    base = read_baseline(baseline) if baseline is not None else None
    runs = case_runs(cases, params_file)
    backend = backend or InlineBackend()
    if progress:
        progress.start(len(runs))
    records: dict[int, dict[str, Any]] = {}
    try:
        for rec in backend.map(runs):
            records[int(rec["run_id"])] = rec
            if progress:
                progress.update(rec)
    finally:
        if progress:
            progress.close()
    outcomes = []
    for i, case in enumerate(cases):
        mine = [records[r.run_id] for r in runs if r.point_id == i]
        outcomes.extend(judge(case, b, mine, base, margin) for b in case.expect.bounds)
    ordered = []
    for r in runs:
        rec = records[r.run_id]
        ordered.append({"scenario": r.label, "seed": r.seed, "status": rec["status"],
                        "error": rec["error"], "wall_s": float(rec["wall_s"]),
                        **{k: float(rec[k]) for k in METRICS}})
    return CheckResult(tuple(cases), tuple(outcomes), tuple(ordered),
                       time.perf_counter() - start, tuple(skipped), started)
