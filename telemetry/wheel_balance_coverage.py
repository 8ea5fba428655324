"""How well the wheel balance (:mod:`telemetry.wheel_balance`) finds B_w, on simulated logs.

``python -m telemetry.wheel_balance_coverage [-n N] [--seconds S] [--window W]
[--body k|both] [--first-run R] [--counts C] [--json] [--dump FILE]`` fits N nominal and N changed
firmware-style logs (:func:`telemetry.replay.firmware_example.field_log`, runs
``R..R+N-1``: the sensed closed loop printed as a firmware prints it, decoded through its
column map; robots as built, or with 30-60 % more wheel friction; a push near 8 s) from
Table I with the column map's sensor facts, and prints per kind: the relative error of
B_w (RMS, mean), the median relative standard error, and the fraction of 95 % intervals
that contain the true B_w (refused logs count as misses), for the bootstrap standard
error the fit reports and, for comparison, the per-window sandwich. ``--counts C`` runs
the same robots with encoders of C counts per revolution instead (what limits the
method: the encoder's rounding). Deterministic.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence

import numpy as np

KINDS: tuple[str, ...] = ("nominal", "changed")


def simulated_log(kind: str, seconds: float, run: int, counts: int | None):
    """``(log, params, FirmwareRun)``: the firmware log of ``kind`` and ``run``, or with
    ``counts`` the same robot and run with encoders of ``counts`` per revolution, as a
    run-log table (the printed CSV's column map knows only its own encoders)."""
    from telemetry.replay import firmware_example as fe

    if counts is None:
        log, fw = fe.field_log(kind, seconds, run)
        return log, fe.logged_params(), fw
    encoders = {"encoders.rw_counts_per_rev": counts, "encoders.wheel_counts_per_rev": counts}
    robot = {**fe.KINDS[kind](np.random.default_rng([run, 0xB0B])), **encoders}  # make_log's draw
    log, fw = fe.field_log(kind, seconds, run, schema="run-log", robot=robot)
    return log, fe.logged_params().replace(encoders), fw


def population(n: int, seconds: float = 12.0, window_s: float = 1.0, body: str = "k",
               first_run: int = 0, progress: Callable[[str], None] | None = None,
               counts: int | None = None) -> dict[str, object]:
    """Fit ``n`` logs of each kind (module docstring; ``counts``: :func:`simulated_log`);
    returns the summary per kind and the per-log values under ``"populations"``."""
    from scipy.stats import norm

    from telemetry.wheel_balance import WheelBalanceError, fit_wheel_friction

    q = float(norm.ppf(0.975))
    out: dict[str, object] = {"window_s": window_s, "body": body, "seconds": seconds,
                              "counts": counts}
    pops: dict[str, list[dict[str, object]]] = {}
    for kind in KINDS:
        per: list[dict[str, object]] = []
        for run in range(first_run, first_run + n):
            log, params, fw = simulated_log(kind, seconds, run, counts)
            truth = float(fw.robot["motor_wheel.viscous_friction"])
            try:
                f = fit_wheel_friction(log, params, window_s, body)  # type: ignore[arg-type]
            except WheelBalanceError as exc:
                per.append({"run": run, "truth": truth, "error": str(exc)})
                continue
            per.append({"run": run, "truth": truth, "fit": f.friction, "se": f.friction_se,
                        "sandwich_se": f.sandwich_se, "windows": f.windows,
                        "rejected": f.rejected})
            if progress:
                progress(f"{kind} {run}: B_w {f.friction:.4f} (true {truth:.4f}, "
                         f"{100 * (f.friction / truth - 1):+.1f} %, se "
                         f"{100 * f.friction_se / truth:.1f} %), {f.windows} windows, "
                         f"{f.rejected} left out")
        pops[kind] = per
        ok = [p for p in per if "fit" in p]
        rel = np.array([p["fit"] / p["truth"] - 1.0 for p in ok])  # type: ignore[operator]
        se = np.array([p["se"] / p["truth"] for p in ok])  # type: ignore[operator]
        sw = np.array([p["sandwich_se"] / p["truth"] for p in ok])  # type: ignore[operator]
        out[kind] = {
            "logs": len(per), "refused": len(per) - len(ok),
            "rms_rel_error": float(np.sqrt(np.mean(rel ** 2))) if ok else math.nan,
            "mean_rel_error": float(np.mean(rel)) if ok else math.nan,
            "median_rel_se": float(np.median(se)) if ok else math.nan,
            "coverage": float(np.sum(np.abs(rel) <= q * se) / len(per)) if per else math.nan,
            "sandwich_coverage": float(np.sum(np.abs(rel) <= q * sw) / len(per))
            if per else math.nan,
        }
    out["populations"] = pops
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from telemetry.replay.calibrate import population_parser, stderr_progress, take_populations

    ap = population_parser("python -m telemetry.wheel_balance_coverage",
                           __doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=1.0, help="window length [s]")
    ap.add_argument("--body", choices=("k", "both"), default="k",
                    help="k: A held at Table I (default); both: A fitted too")
    ap.add_argument("--first-run", type=int, default=0)
    ap.add_argument("--counts", type=int, help="encoder counts per revolution of the "
                    "simulated robots (default: the firmware logs' own, printed CSV); "
                    "another value makes run-log tables of the same robots and runs")
    args = ap.parse_args(argv)
    if args.n < 1 or args.seconds <= 0 or args.window <= 0 or (
            args.counts is not None and args.counts < 1):
        print("wheel_balance_coverage: -n, --seconds, --window and --counts must be "
              "positive", file=sys.stderr)
        return 2
    out = population(args.n, args.seconds, args.window, args.body, args.first_run,
                     stderr_progress("wheel balance"), args.counts)
    take_populations(out, args.dump)
    if args.json:
        print(json.dumps(out))
        return 0
    enc = "" if args.counts is None else f", {args.counts} counts/rev (run-log tables)"
    print(f"B_w from the wheel balance, body={args.body}, {args.window:g} s windows, "
          f"{args.seconds:g} s logs, runs {args.first_run}..{args.first_run + args.n - 1}{enc}")
    for kind in KINDS:
        s = out[kind]
        assert isinstance(s, dict)
        print(f"{kind:8s} {s['logs']} logs ({s['refused']} refused): error RMS "
              f"{100 * s['rms_rel_error']:.1f} %, mean {100 * s['mean_rel_error']:+.1f} %; "
              f"median se {100 * s['median_rel_se']:.1f} %; 95 % coverage "
              f"{100 * s['coverage']:.0f} % (sandwich {100 * s['sandwich_coverage']:.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
