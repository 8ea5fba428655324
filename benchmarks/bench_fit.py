"""How long ``telemetry fit`` takes on a firmware-style log, by method, as ratios.

    PYTHONPATH=. python benchmarks/bench_fit.py [--seconds 20] [--windows 90]
                                               [--methods auto prediction] [--json]

Makes one simulated firmware-style log (``telemetry.replay.firmware_example``, the
changed robot) of ``--seconds`` and fits the default free set to it with each
``--methods`` in turn (``auto``, the default: the reaction wheel's inertia and friction
from its momentum balance, the wheel friction by the prediction fit; ``prediction``:
all three by the prediction fit), timing each whole fit (preparation, the balance and
its bootstrap, the identifiability check, the optimizer, the held parameters'
sensitivities) by wall and process CPU time. The figure to compare with the one-minute
budget for a 20 s log is ``wall_s``; ``log_s_per_cpu_s`` is the machine-independent
ratio, and ``cpu_ratio_to_first`` each method's CPU time over the first one's, measured
in the same run.
"""

from __future__ import annotations

import argparse
import json
import time

from telemetry.fit import DEFAULT_FREE, METHODS, fit
from telemetry.replay.firmware_example import field_log, logged_params


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--windows", type=int, default=90)
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=["auto", "prediction"])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    log, _ = field_log("changed", args.seconds, 3)
    out: dict[str, object] = {"log_seconds": args.seconds, "free": list(DEFAULT_FREE),
                              "methods": {}}
    first_cpu = None
    for method in args.methods:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        result = fit(log, logged_params(), DEFAULT_FREE, method=method,
                     windows=args.windows)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        first_cpu = cpu if first_cpu is None else first_cpu
        row = {"windows": result.windows, "evaluations": result.evaluations,
               "wall_s": wall, "cpu_s": cpu, "log_s_per_cpu_s": args.seconds / cpu,
               "cpu_ratio_to_first": cpu / first_cpu,
               "by": {e.name: e.method for e in result.estimates}}
        out["methods"][method] = row  # type: ignore[index]
        if not args.json:
            print(f"--method {method}: fit of a {args.seconds:.0f} s log, "
                  f"{result.windows} windows, {result.evaluations} evaluations: "
                  f"{wall:.1f} s wall, {cpu:.1f} s CPU ({row['log_s_per_cpu_s']:.1f} s of "
                  f"log per CPU second; {row['cpu_ratio_to_first']:.2f}x the first's CPU)")
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
