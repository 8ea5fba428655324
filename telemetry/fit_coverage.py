"""How often ``telemetry fit``'s 95 % intervals cover the truth, on simulated field logs.

``python -m telemetry.fit_coverage [--logs N] [--seconds S] [--windows W] [--seed K]
[--reference R] [--method M] [--first K] [--dump FILE] [--json]`` (or ``--merge FILE
...``: ranges run apart, reported as one) fits ``N`` firmware-style logs
(:mod:`telemetry.replay.firmware_example`: the sensed closed loop printed as a firmware
prints it, decoded through its column map, with a push near 8 s) of robots
whose parameters are known:

* every parameter of :data:`~telemetry.replay.firmware_example.BUILD_SPREAD` drawn as a
  robot as built (the parts the fit does not free are not Table I either);
* on top, the free ones changed (:data:`CHANGES`): the reaction wheel's inertia by
  ±15 %, both motors' friction by ±40 %;
* the GY-86 model's gyro bias (:data:`GYRO_BIAS_SIGMA_DPS`, after the start-up
  calibration), noise and quantization.

Each log is fitted from Table I (with the column map's sensor facts) with
:data:`telemetry.fit.DEFAULT_FREE` free and ``--method`` (``telemetry fit``'s, default
``auto``: the reaction wheel's inertia and friction from its momentum balance, the wheel
friction by the prediction fit), and the script reports, per parameter, the fraction of
the 95 % intervals that contain the truth (with the binomial interval the
population's size allows), the median relative error, the median relative interval
half-width, the errors over their stated standard errors (mean and RMS) and which
method gave it; a log on which ``auto`` fell
back from the balance is listed. Deterministic for one ``--seed``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CHANGES: dict[str, float] = {
    "robot.rw_inertia": 0.15,
    "motor_rw.viscous_friction": 0.40,
    "motor_wheel.viscous_friction": 0.40,
}
"""Relative half-width of the uniform change of each free parameter, on top of the
build spread."""
GYRO_BIAS_SIGMA_DPS = 0.5
"""Residual gyro bias after the start-up calibration [deg/s] (the twin's GY-86 default)."""


@dataclass
class Coverage:
    """Per parameter: how many logs, how many intervals covered the truth, the errors."""

    logs: int = 0
    covered: dict[str, int] = field(default_factory=dict)
    rel_errors: dict[str, list[float]] = field(default_factory=dict)
    rel_halfwidths: dict[str, list[float]] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)
    """Logs the fit refused, with the reason (they count as not covered)."""
    methods: dict[str, dict[str, int]] = field(default_factory=dict)
    """Per parameter: how many logs each method (``"balance"``, ``"prediction"``) gave it."""
    fallbacks: list[str] = field(default_factory=list)
    """Logs on which the momentum balance was not used, with the fit's warning."""
    z_scores: dict[str, list[float]] = field(default_factory=dict)
    """Per parameter: (fitted − true) / stated standard error, per log. Honest standard
    errors give mean 0 and RMS 1; a mean away from 0 is a bias the interval does not
    count, an RMS above 1 an error larger than stated."""

    def merged(self, other: Coverage) -> Coverage:
        """This population and ``other`` (another range of ``--first``) as one."""
        names = list(dict.fromkeys([*self.covered, *other.covered]))
        methods = {n: dict(self.methods.get(n, {})) for n in names}
        for n in names:
            for m, k in other.methods.get(n, {}).items():
                methods[n][m] = methods[n].get(m, 0) + k
        return Coverage(self.logs + other.logs,
                        {n: self.covered.get(n, 0) + other.covered.get(n, 0) for n in names},
                        {n: [*self.rel_errors.get(n, []), *other.rel_errors.get(n, [])]
                         for n in names},
                        {n: [*self.rel_halfwidths.get(n, []),
                             *other.rel_halfwidths.get(n, [])] for n in names},
                        [*self.failed, *other.failed], methods,
                        [*self.fallbacks, *other.fallbacks],
                        {n: [*self.z_scores.get(n, []), *other.z_scores.get(n, [])]
                         for n in names})

    def fraction(self, name: str) -> float:
        """Fraction of the logs whose interval covered the truth (refusals count as misses)."""
        return self.covered.get(name, 0) / self.logs if self.logs else float("nan")

    def interval(self, name: str) -> tuple[float, float]:
        """Clopper–Pearson 95 % interval of the coverage fraction: what the population's
        size allows one to say about the intervals' true coverage."""
        from scipy.stats import beta

        k, n = self.covered.get(name, 0), self.logs
        if n == 0:
            return (math.nan, math.nan)
        low = float(beta.ppf(0.025, k, n - k + 1)) if k > 0 else 0.0
        high = float(beta.ppf(0.975, k + 1, n - k)) if k < n else 1.0
        return (low, high)

    def to_json(self) -> dict[str, object]:
        return {"logs": self.logs, "failed": self.failed, "fallbacks": self.fallbacks,
                "params": {n: self._param_json(n) for n in self.covered}}

    def _param_json(self, n: str) -> dict[str, object]:
        z = np.asarray(self.z_scores.get(n, []), dtype=float)
        return {"coverage": self.fraction(n), "covered": self.covered[n],
                "coverage_ci95": list(self.interval(n)),
                "z_mean": float(np.mean(z)) if len(z) else None,
                "z_rms": float(np.sqrt(np.mean(z ** 2))) if len(z) else None,
                "methods": self.methods.get(n, {}),
                "median_abs_rel_error": float(np.median(np.abs(self.rel_errors[n])))
                if self.rel_errors.get(n) else None,
                "mean_rel_error": float(np.mean(self.rel_errors[n]))
                if self.rel_errors.get(n) else None,
                "median_rel_halfwidth": float(np.median(self.rel_halfwidths[n]))
                if self.rel_halfwidths.get(n) else None}


def robot_of(index: int, seed: int) -> dict[str, float]:
    """Dotted overrides of population member ``index``: built, then changed (module
    docstring)."""
    from telemetry.replay.firmware_example import built_robot
    from twin.params import Params

    rng = np.random.default_rng([seed, index, 0xC0E])
    robot = built_robot(rng)
    change = {n: robot.get(n, Params().flat()[n]) * (1.0 + rng.uniform(-h, h))
              for n, h in CHANGES.items()}
    flat = Params().replace(robot).replace(change).flat()  # J_br follows J_r
    out = {n: flat[n] for n in {**robot, **change}}
    out["imu.gyro_bias_sigma"] = GYRO_BIAS_SIGMA_DPS
    return out


def run(logs: int, seconds: float, windows: int, seed: int,
        on_log: Callable[[int, dict[str, object], Coverage], None] | None = None,
        reference: str = "auto", method: str = "auto", first: int = 0) -> Coverage:
    """Fit ``logs`` simulated logs (module docstring), population members ``first`` to
    ``first + logs - 1``, and count the covered intervals; ``on_log(i, row, counts)``
    gets each log's per-parameter value, truth, interval, hit and method, and the counts
    so far. Each member's robot and
    log depend on its index and ``seed`` only, so ranges run apart and merged
    (:meth:`Coverage.merged`) give the figures of one run."""
    from telemetry.fit import DEFAULT_FREE, FitError, fit
    from telemetry.replay.firmware_example import field_log, logged_params

    cov = Coverage(covered={n: 0 for n in DEFAULT_FREE},
                   rel_errors={n: [] for n in DEFAULT_FREE},
                   rel_halfwidths={n: [] for n in DEFAULT_FREE},
                   methods={n: {} for n in DEFAULT_FREE},
                   z_scores={n: [] for n in DEFAULT_FREE})
    for i in range(first, first + logs):
        robot = robot_of(i, seed)
        log, _ = field_log("nominal", seconds, seed * 10_000 + i, robot=robot)
        cov.logs += 1
        try:
            result = fit(log, logged_params(), DEFAULT_FREE, method=method,
                         windows=windows, reference=reference)
        except FitError as exc:
            cov.failed.append(f"log {i}: {exc}")
            if on_log is not None:
                on_log(i, {}, cov)
            continue
        cov.fallbacks += [f"log {i}: {w}" for w in result.warnings
                          if w.startswith("momentum balance not used")]
        row: dict[str, object] = {}
        for e in result.estimates:
            truth = robot[e.name]
            low, high = e.ci95
            hit = low <= truth <= high
            cov.covered[e.name] += int(hit)
            cov.rel_errors[e.name].append(e.value / truth - 1.0)
            cov.rel_halfwidths[e.name].append((high - e.value) / truth)
            cov.z_scores[e.name].append((e.value - truth) / e.stderr)
            cov.methods[e.name][e.method] = cov.methods[e.name].get(e.method, 0) + 1
            row[e.name] = {"value": e.value, "truth": truth, "ci95": [low, high],
                           "covered": hit, "method": e.method}
        if on_log is not None:
            on_log(i, row, cov)
    return cov


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m telemetry.fit_coverage",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--windows", type=int, default=90)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--reference", default="auto",
                    help="the fit's reference state (telemetry fit --reference)")
    ap.add_argument("--method", choices=("auto", "balance", "prediction"), default="auto",
                    help="the fit's method (telemetry fit --method)")
    ap.add_argument("--first", type=int, default=0, metavar="K",
                    help="start at population member K (run ranges apart, then --merge)")
    ap.add_argument("--dump", metavar="FILE", help="also write the counts and every log's "
                    "errors as JSON, for --merge")
    ap.add_argument("--merge", nargs="+", metavar="FILE",
                    help="fit nothing: report the --dump files of ranges run apart as one")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    def progress(i: int, row: dict[str, object], cov: Coverage) -> None:
        if args.dump:  # after every log, so an interrupted run keeps what it did
            Path(args.dump).write_text(json.dumps(dataclasses.asdict(cov)), encoding="utf-8")
        cells = ", ".join(f"{n.split('.')[-2] if n.count('.') else n}.{n.split('.')[-1]} "
                          f"{'in' if r['covered'] else 'OUT'}"  # type: ignore[index]
                          for n, r in row.items())
        print(f"log {i + 1}/{args.first + args.logs}: {cells}", file=sys.stderr, flush=True)

    if args.merge:
        cov = Coverage()
        for path in args.merge:
            cov = cov.merged(Coverage(**json.loads(Path(path).read_text(encoding="utf-8"))))
    else:
        cov = run(args.logs, args.seconds, args.windows, args.seed, progress,
                  args.reference, args.method, args.first)
    if args.dump:
        Path(args.dump).write_text(json.dumps(dataclasses.asdict(cov)), encoding="utf-8")
    if args.json:
        print(json.dumps(cov.to_json()))
    else:
        for name, doc in cov.to_json()["params"].items():  # type: ignore[union-attr]
            methods = ", ".join(f"{m} {k}" for m, k in doc["methods"].items())
            low, high = doc["coverage_ci95"]
            z = (f"; error / stated standard error: mean {doc['z_mean']:+.2f}, RMS "
                 f"{doc['z_rms']:.2f}" if doc["z_mean"] is not None else "")
            print(f"{name}: 95 % intervals cover the truth in {doc['coverage']:.1%} "
                  f"({doc['covered']} of {cov.logs} logs; binomial 95 % interval "
                  f"{low:.1%}–{high:.1%}); median |error| "
                  f"{doc['median_abs_rel_error']:.1%}, mean error "
                  f"{doc['mean_rel_error']:+.2%}, median half-width "
                  f"{doc['median_rel_halfwidth']:.1%} ({methods}){z}")
        for f in cov.failed:
            print(f"refused: {f}")
        for f in cov.fallbacks:
            print(f"fell back: {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
