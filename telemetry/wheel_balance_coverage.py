"""How well the wheel balance (:mod:`telemetry.wheel_balance`) finds B_w, on simulated logs.

``python -m telemetry.wheel_balance_coverage [-n N] [--seconds S] [--window W]
[--body k|both] [--first-run R] [--json] [--dump FILE]`` fits N nominal and N changed
firmware-style logs (:func:`telemetry.replay.firmware_example.field_log`, runs
``R..R+N-1``: the sensed closed loop printed as a firmware prints it, decoded through its
column map; robots as built, or with 30-60 % more wheel friction; a push near 8 s) from
Table I with the column map's sensor facts, and prints per kind: the relative error of
B_w (RMS, mean), the median relative standard error, and the fraction of 95 % intervals
that contain the true B_w (refused logs count as misses), for the bootstrap standard
error the fit reports and, for comparison, the per-window sandwich. Deterministic.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence

import numpy as np

KINDS: tuple[str, ...] = ("nominal", "changed")


def population(n: int, seconds: float = 12.0, window_s: float = 1.0, body: str = "k",
               first_run: int = 0, progress: Callable[[str], None] | None = None
               ) -> dict[str, object]:
    """Fit ``n`` logs of each kind (module docstring); returns the summary per kind and
    the per-log values under ``"populations"``."""
    from scipy.stats import norm

    from telemetry.replay.firmware_example import field_log, logged_params
    from telemetry.wheel_balance import WheelBalanceError, fit_wheel_friction

    q = float(norm.ppf(0.975))
    out: dict[str, object] = {"window_s": window_s, "body": body, "seconds": seconds}
    pops: dict[str, list[dict[str, object]]] = {}
    for kind in KINDS:
        per: list[dict[str, object]] = []
        for run in range(first_run, first_run + n):
            log, fw = field_log(kind, seconds, run)
            truth = float(fw.robot["motor_wheel.viscous_friction"])
            try:
                f = fit_wheel_friction(log, logged_params(), window_s, body)  # type: ignore[arg-type]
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
    args = ap.parse_args(argv)
    if args.n < 1 or args.seconds <= 0 or args.window <= 0:
        print("wheel_balance_coverage: -n, --seconds and --window must be positive",
              file=sys.stderr)
        return 2
    out = population(args.n, args.seconds, args.window, args.body, args.first_run,
                     stderr_progress("wheel balance"))
    take_populations(out, args.dump)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"B_w from the wheel balance, body={args.body}, {args.window:g} s windows, "
          f"{args.seconds:g} s logs, runs {args.first_run}..{args.first_run + args.n - 1}")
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
