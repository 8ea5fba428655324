"""Study throughput: runs per minute on 1 and 2 workers, and the parallel efficiency.

    python benchmarks/bench_study.py [--runs 24] [--seconds 2] [--dask]

Runs the same study (``--runs`` points of ``--seconds`` simulated seconds, the paper's
scenario with the reaction wheel LPF cutoff swept) inline with one worker, on a spawned
pool of two processes and, with ``--dask``, on a two-process Dask LocalCluster. Wall time
covers the whole study, pool start-up included, as a user sees it. Efficiency is
``rate(2) / (2 · rate(1))``: 1.0 is perfect scaling. Prints one JSON object. The
machines are shared and noisy: quote the ratio, and the best of ``--repeat``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from twin.study import make_backend, parse_spec, run_study


def rate(spec, workers: int, dask: str | None, repeat: int) -> float:
    """Best runs per minute over ``repeat`` whole studies."""
    best = 0.0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            result = run_study(spec, out, backend=make_backend(workers, dask), plots=False)
            wall = time.perf_counter() - start
        best = max(best, result.runs / wall * 60.0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=24)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--dask", action="store_true", help="also a 2-process LocalCluster")
    args = ap.parse_args()
    spec = parse_spec({
        "study": {"name": "bench", "seconds": args.seconds},
        "vary": [{"name": "motor_rw.lpf_cutoff",
                  "grid": {"start": 10.0, "stop": 60.0, "num": args.runs}}],
    })
    r1 = rate(spec, 1, None, args.repeat)
    r2 = rate(spec, 2, None, args.repeat)
    out = {"runs": args.runs, "seconds_per_run": args.seconds,
           "runs_per_min_1": round(r1, 1), "runs_per_min_2": round(r2, 1),
           "efficiency_2": round(r2 / (2 * r1), 3)}
    if args.dask:
        rd = rate(spec, 2, "local", args.repeat)
        out["runs_per_min_dask_2"] = round(rd, 1)
        out["efficiency_dask_2"] = round(rd / (2 * r1), 3)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
