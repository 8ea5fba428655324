"""Calibrate a fit-based gate: does fitting the changed parameters tell a changed robot?

``python -m telemetry.replay.calibrate_fit [-n N] [--seconds S] [--windows W] [--no-plant]
[--json]`` makes the same populations as :mod:`telemetry.replay.calibrate` (N nominal
and N changed-robot firmware-style logs on a calibration set, runs ``0..N-1``, and a
held-out set, runs ``N..2N-1``) and fits each log with :func:`telemetry.fit.fit`
(:data:`FREE`: the reaction wheel's inertia and the travel wheel's motor friction, from
Table I with the column map's sensor facts, the default reference, ``W`` windows). The
candidate metrics are the fitted values as multiples of nominal (``fit.<name>``, e.g.
``fit.robot.rw_inertia`` = 1.04 for 4 % above Table I). A changed robot is heavier and
more sluggish, so each gate is one-sided: it fails a log whose ratio lies above the
worst nominal calibration value plus :data:`~telemetry.replay.calibrate.MARGIN` of the
nominal range, exactly as :func:`telemetry.replay.calibrate.choose_gates` places the
plant gates. A fit the log refuses counts as failing (NaN never passes).

Gate sets are chosen on the calibration set and scored on the held-out set: the
robots' true values (``truth.<name>``, what a perfect fit would give: the ceiling), the
fit metrics alone, the plant-replay metrics alone (the existing procedure, so all three
share the same logs) and both together (greedy, at most
:data:`~telemetry.replay.calibrate.MAX_GATES`). ``--no-plant`` skips the plant replay.
Progress goes to stderr, the result to stdout.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence

from telemetry.replay.calibrate import (
    CANDIDATES,
    Gate,
    choose_gates,
    population_parser,
    rates,
    replay_metrics,
    separation,
    stderr_progress,
    take_populations,
)

FREE: tuple[str, ...] = ("robot.rw_inertia", "motor_wheel.viscous_friction")
"""The parameters fitted: the two the changed robots change."""
FIT_CANDIDATES: tuple[str, ...] = tuple(f"fit.{n}" for n in FREE)
"""Fit metrics a gate may use: the fitted value over its nominal one."""
TRUTH_CANDIDATES: tuple[str, ...] = tuple(f"truth.{n}" for n in FREE)
"""The simulated robot's true values over nominal: the gate a perfect fit would make
(the ceiling of any gate on these parameters)."""
WINDOWS = 30
"""Fit windows per log (``telemetry fit``'s default is 90; 30 keeps a log near 2 s)."""


def fit_metrics(kind: str, run: int, seconds: float, windows: int = WINDOWS
                ) -> dict[str, float]:
    """``fit.<name>``: fitted value / nominal of each of :data:`FREE` on one simulated
    firmware log (NaN when the fit refuses the log); ``truth.<name>``: the robot's own
    value / nominal."""
    from telemetry.fit import FitError, fit
    from telemetry.replay.firmware_example import field_log, logged_params

    log, fw_run = field_log(kind, seconds, run)
    nominal = logged_params().flat()
    out = {f"truth.{n}": fw_run.robot.get(n, nominal[n]) / nominal[n] for n in FREE}
    try:
        result = fit(log, logged_params(), FREE, windows=windows)
    except FitError:
        return out | {name: math.nan for name in FIT_CANDIDATES}
    return out | {f"fit.{e.name}": e.value / e.nominal for e in result.estimates}


def population(kind: str, runs: Sequence[int], seconds: float, windows: int, plant: bool,
               progress: Callable[[str], None] | None = None) -> list[dict[str, float]]:
    """Fit (and with ``plant`` also plant-replay) metrics of each run's log."""
    out = []
    for i, run in enumerate(runs):
        m = fit_metrics(kind, run, seconds, windows)
        if plant:
            m.update(replay_metrics(kind, run, seconds))
        out.append(m)
        if progress is not None:
            progress(f"{kind} {i + 1}/{len(runs)}")
    return out


def _gates_json(gates: Sequence[Gate]) -> list[dict[str, object]]:
    return [{"name": g.name, "threshold": g.threshold, "op": ">=" if g.at_least else "<=|x|",
             "calibration_detection": g.detection} for g in gates]


def fit_errors(logs: Sequence[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per parameter of :data:`FREE`, over ``logs``: the median and 90th percentile of
    ``|fitted / true - 1|`` (refused fits left out)."""
    import numpy as np

    out = {}
    for name in FREE:
        err = np.array([abs(m[f"fit.{name}"] / m[f"truth.{name}"] - 1.0) for m in logs])
        err = err[np.isfinite(err)]
        out[name] = {"median_abs_rel_error": float(np.median(err)) if err.size else math.nan,
                     "p90_abs_rel_error": float(np.quantile(err, 0.9)) if err.size
                     else math.nan}
    return out


def calibrate(n: int, seconds: float, windows: int = WINDOWS, plant: bool = True,
              progress: Callable[[str], None] | None = None) -> dict[str, object]:
    """The whole procedure (module docstring); JSON-ready."""
    cal, held = range(n), range(n, 2 * n)
    nom_c = population("nominal", cal, seconds, windows, plant, progress)
    chg_c = population("changed", cal, seconds, windows, plant, progress)
    nom_h = population("nominal", held, seconds, windows, plant, progress)
    chg_h = population("changed", held, seconds, windows, plant, progress)
    sets = {"truth": TRUTH_CANDIDATES, "fit": FIT_CANDIDATES}
    if plant:
        sets |= {"plant": CANDIDATES, "combined": FIT_CANDIDATES + CANDIDATES}
    out: dict[str, object] = {"n": n, "seconds": seconds, "windows": windows}
    for label, candidates in sets.items():
        gates = choose_gates(nom_c, chg_c, candidates)
        out[label] = {"gates": _gates_json(gates),
                      "calibration": rates(gates, nom_c, chg_c),
                      "held_out": rates(gates, nom_h, chg_h)}
    out["separation"] = separation([*nom_c, *nom_h], [*chg_c, *chg_h],
                                   FIT_CANDIDATES + (CANDIDATES if plant else ()))
    out["fit_error"] = fit_errors([*nom_c, *chg_c, *nom_h, *chg_h])
    out["populations"] = {"calibration": {"nominal": nom_c, "changed": chg_c},
                          "held_out": {"nominal": nom_h, "changed": chg_h}}
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = population_parser("python -m telemetry.replay.calibrate_fit",
                           __doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=WINDOWS, help="fit windows per log")
    ap.add_argument("--no-plant", action="store_true", help="fit metrics only")
    args = ap.parse_args(argv)
    out = calibrate(args.n, args.seconds, args.windows, not args.no_plant,
                    stderr_progress("calibrate_fit"))
    take_populations(out, args.dump)
    if args.json:
        print(json.dumps(out))
        return 0
    for label in ("truth", "fit", "plant", "combined"):
        if label not in out:
            continue
        r = out[label]
        print(f"{label} gates:")
        for g in r["gates"]:  # type: ignore[index]
            print(f'  {g["name"]} {g["op"]} {g["threshold"]:.4g}: calibration detection '
                  f'{100 * g["calibration_detection"]:.0f} %')
        for key in ("calibration", "held_out"):
            s = r[key]  # type: ignore[index]
            print(f"  {key}: false alarms {100 * s['false_alarm']:.0f} % of "
                  f"{s['nominal_logs']}, detection {100 * s['detection']:.0f} % of "
                  f"{s['changed_logs']}")
    for name, e in out["fit_error"].items():  # type: ignore[union-attr]
        print(f"fitted {name} off the truth: median {100 * e['median_abs_rel_error']:.1f} %, "
              f"90th percentile {100 * e['p90_abs_rel_error']:.1f} %")
    print("separation over both sets (0.5 chance, 1 perfect), best first:")
    for d in out["separation"][:6]:  # type: ignore[index]
        print(f"  {d['name']}: {d['separation']:.2f} (median nominal "
              f"{d['nominal_median']:.4g}, changed {d['changed_median']:.4g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
