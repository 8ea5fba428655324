"""How long ``telemetry fit`` takes on a firmware-style log, as a ratio to the log's length.

    PYTHONPATH=. python benchmarks/bench_fit.py [--seconds 20] [--windows 40] [--json]

Makes one simulated firmware-style log (``telemetry.replay.firmware_example``, the
changed robot) of ``--seconds`` and fits the default free set to it, timing the whole
fit (preparation, the identifiability check, the optimizer, the held parameters'
sensitivities) by wall and process CPU time. The figure to compare with the one-minute
budget for a 20 s log is ``wall_s``; ``log_s_per_cpu_s`` is the machine-independent ratio.
"""

from __future__ import annotations

import argparse
import json
import time

from telemetry.fit import DEFAULT_FREE, fit
from telemetry.replay.firmware_example import field_log, logged_params


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--windows", type=int, default=90)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    log, _ = field_log("changed", args.seconds, 3)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = fit(log, logged_params(), DEFAULT_FREE, windows=args.windows)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    out = {"log_seconds": args.seconds, "windows": result.windows,
           "evaluations": result.evaluations, "wall_s": wall, "cpu_s": cpu,
           "log_s_per_cpu_s": args.seconds / cpu, "free": list(DEFAULT_FREE)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"fit of a {args.seconds:.0f} s log, {result.windows} windows, "
              f"{result.evaluations} evaluations: {wall:.1f} s wall, {cpu:.1f} s CPU "
              f"({out['log_s_per_cpu_s']:.1f} s of log per CPU second)")


if __name__ == "__main__":
    main()
