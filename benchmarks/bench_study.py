"""Study throughput: runs per minute on 1 and 2 workers, and the parallel efficiency.

    python benchmarks/bench_study.py [--runs 24] [--seconds 2] [--dask] [--spawn]

Runs the same study (``--runs`` points of ``--seconds`` simulated seconds, the paper's
scenario with the reaction wheel LPF cutoff swept) inline with one worker, on a spawned
pool of two processes (forked from a warm fork server, the default; ``--spawn`` adds
cold spawned workers) and, with ``--dask``, on a two-process Dask LocalCluster. Wall time
covers the whole study, pool start-up included, as a user sees it. Efficiency is
``rate(2) / (2 · rate(1))``: 1.0 is perfect scaling. Prints one JSON object. The
machines are shared and noisy: quote the ratio, and the best of ``--repeat``. Two
diagnostics per backend tell the causes apart: ``run_wall_s`` (a run's mean wall time in
its worker: above the inline figure, the workers are short of cores) and ``overhead_s``
(study wall time minus the runs' time shared over the workers: start-up and dispatch).
The fork server outlives a study, so with ``--repeat`` > 1 the default pool's later
repeats start warm, as a second study in one Python process would; a ``twin study``
command starts it cold every time (the first repeat).
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
import time
from pathlib import Path

from twin.study import make_backend, parse_spec, run_study
from twin.study.backends import ProcessBackend


def rate(spec, workers: int, dask: str | None, repeat: int,
         start_method: str | None = None) -> tuple[float, float, float]:
    """Best runs per minute over ``repeat`` whole studies, with that study's mean wall
    time per run (in its worker) and its overhead: study wall time minus the runs' wall
    time shared over the workers (pool start-up, imports, dispatch, tables)."""
    best = (0.0, 0.0, 0.0)
    for _ in range(repeat):
        backend = (ProcessBackend(workers, start_method) if start_method
                   else make_backend(workers, dask))
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            result = run_study(spec, out, backend=backend, plots=False)
            wall = time.perf_counter() - start
            with open(Path(out) / "timing.csv") as f:
                run_walls = [float(r["wall_s"]) for r in csv.DictReader(f)]
        per_min = result.runs / wall * 60.0
        if per_min > best[0]:
            best = (per_min, sum(run_walls) / len(run_walls),
                    wall - sum(run_walls) / workers)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=24)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--dask", action="store_true", help="also a 2-process LocalCluster")
    ap.add_argument("--spawn", action="store_true",
                    help="also the process pool with spawned (cold) workers")
    args = ap.parse_args()
    spec = parse_spec({
        "study": {"name": "bench", "seconds": args.seconds},
        "vary": [{"name": "motor_rw.lpf_cutoff",
                  "grid": {"start": 10.0, "stop": 60.0, "num": args.runs}}],
    })
    out: dict[str, float] = {"runs": args.runs, "seconds_per_run": args.seconds}
    r1 = 0.0
    for name, workers, dask, method, wanted in (
            ("1", 1, None, None, True), ("2", 2, None, None, True),
            ("2_spawn", 2, None, "spawn", args.spawn), ("dask_2", 2, "local", None, args.dask)):
        if not wanted:
            continue
        r, run_wall, overhead = rate(spec, workers, dask, args.repeat, method)
        r1 = r1 or r
        out[f"runs_per_min_{name}"] = round(r, 1)
        out[f"run_wall_s_{name}"] = round(run_wall, 3)
        out[f"overhead_s_{name}"] = round(overhead, 2)
        if workers == 2:
            out[f"efficiency_{name}"] = round(r / (2 * r1), 3)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
