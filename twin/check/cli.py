"""``twin check``: the parser and the thin command over :mod:`twin.check` (docs/check.md).

Exit codes: 0 every expectation holds; 2 bad input (a path, a scenario or ``[expect]``
field, a parameter file, a baseline); 3 a run raised (simulation error) and broke a
bound; 4 an expectation failed (a broken bound or a regression against the baseline).
``--max-push`` exits 0 when the search ran.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from twin.study.backends import Backend

EXIT_OK, EXIT_INPUT, EXIT_SIM, EXIT_FAILED = 0, 2, 3, 4
CONTROLLERS = ("lqr", "pid", "survey-lqr")
SENSOR_MODES = ("gy86", "ideal", "truth")


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """Add the ``check`` subcommand to the ``twin`` parser's subparsers."""
    from twin.argtypes import float_in, int_in
    from twin.check.settings import (
        DEFAULT_HIGH,
        DEFAULT_LOW,
        DEFAULT_MARGIN,
        DEFAULT_RESOLUTION,
        RESULTS,
    )
    from twin.limits import MAX_IMPULSE, MAX_SECONDS

    ck = sub.add_parser("check", parents=[common],
                        help="run scenario files' [expect] bounds; exit 4 if one fails "
                             "(docs/check.md)")
    ck.add_argument("paths", nargs="+", metavar="PATH",
                    help="scenario files, or folders of them (their *.toml)")
    ck.add_argument("--controller", action="append", choices=CONTROLLERS,
                    help="controller where a file's [expect] names none (default lqr); "
                         "with --max-push, repeat for several (default all)")
    ck.add_argument("--sensors", action="append", choices=SENSOR_MODES,
                    help="sensor mode where a file's [expect] names none (default gy86); "
                         "with --max-push, repeat for several (default all)")
    ck.add_argument("--seconds", type=float_in(0.0, MAX_SECONDS, low_inclusive=False),
                    default=10.0,
                    help="simulated time of a scenario without a duration [s] (default 10)")
    ck.add_argument("--workers", type=int_in(1, 1024), metavar="N",
                    help="worker processes (default: all cores; 2 with --dask local)")
    ck.add_argument("--dask", metavar="ADDRESS|local",
                    help="run on a Dask scheduler, or 'local' for a LocalCluster")
    ck.add_argument("--out", default="runs/check", metavar="DIR",
                    help=f"where {RESULTS} goes (a later --baseline); default runs/check")
    ck.add_argument("--json", action="store_true", help="print the results as one JSON object")
    ck.add_argument("--junit", metavar="FILE", help="write JUnit XML for CI systems")
    ck.add_argument("--baseline", metavar="DIR",
                    help=f"fail on a regression against DIR/{RESULTS} (a previous --out)")
    ck.add_argument("--margin", type=float_in(0.0, 100.0), default=DEFAULT_MARGIN, metavar="FRAC",
                    help="allowed worsening against the baseline, as a fraction of each "
                         f"bound's size (default {DEFAULT_MARGIN:g})")
    ck.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    ck.add_argument("--max-push", action="store_true",
                    help="instead: bisect the largest magnitude of the (one) scenario's "
                         "impulses that every seed survives, per controller and sensors")
    ck.add_argument("--push-range", type=float_in(0.0, MAX_IMPULSE), nargs=2,
                    metavar=("LOW", "HIGH"),
                    default=(DEFAULT_LOW, DEFAULT_HIGH),
                    help=f"--max-push search bounds [N] (default {DEFAULT_LOW:g} "
                         f"{DEFAULT_HIGH:g})")
    ck.add_argument("--push-resolution", type=float_in(0.0, MAX_IMPULSE, low_inclusive=False),
                    default=DEFAULT_RESOLUTION,
                    metavar="N", help=f"--max-push resolution [N] (default "
                                      f"{DEFAULT_RESOLUTION:g})")
    ck.add_argument("--seeds", type=int_in(1, 10_000), default=4, metavar="N",
                    help="--max-push: seeds 0..N-1 that must all survive (default 4)")
    ck.set_defaults(func=cmd_check)


def _backend(args: argparse.Namespace) -> Backend:
    """The backend of --workers and --dask, as `twin study` chooses it."""
    from twin.study import make_backend

    workers = args.workers or (2 if args.dask == "local" else os.cpu_count() or 1)
    return make_backend(workers, args.dask)


def cmd_max_push(args: argparse.Namespace) -> int:
    """``twin check --max-push SCENARIO``: one line per controller × sensors."""
    from twin.check.maxpush import PushSearchError, largest_rejected_push
    from twin.study import BackendError

    if len(args.paths) != 1 or not Path(args.paths[0]).is_file():
        print("twin: error: --max-push takes one scenario file", file=sys.stderr)
        return EXIT_INPUT
    cases = [(c, s) for c in (args.controller or CONTROLLERS)
             for s in (args.sensors or SENSOR_MODES)]

    def on_round(n: int, total: int, runs: int) -> None:
        if not args.no_progress:
            print(f"max-push: round {n} of at most {total}, {runs} runs", file=sys.stderr)

    low, high = args.push_range
    try:
        found = largest_rejected_push(args.paths[0], cases, low=low, high=high,
                                      resolution=args.push_resolution,
                                      seeds=range(max(args.seeds, 0)),
                                      params_file=args.params, backend=_backend(args),
                                      on_round=on_round)
    except (PushSearchError, BackendError) as exc:
        print(f"twin: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    if args.json:
        print(json.dumps({"scenario": args.paths[0], "low": low, "high": high,
                          "resolution": args.push_resolution, "seeds": args.seeds,
                          "cases": [c.as_json() for c in found]}))
        return EXIT_OK
    for c in found:
        if c.rejected is None:
            text = f"falls even at {c.falls:.2f} {c.unit} (the search's low end)"
        elif c.falls is None:
            text = f"rejects {c.rejected:.2f} {c.unit} or more (the search's high end)"
        else:
            text = f"rejects {c.rejected:.2f} {c.unit}, falls at {c.falls:.2f} {c.unit}"
        print(f"{c.controller:10s} {c.sensors:5s}: {text} ({c.runs} runs)")
    return EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    """Run the expectations of the scenario files given; exit 0, 3 or 4."""
    from twin.check.report import format_lines, write_junit
    from twin.check.settings import RESULTS
    from twin.check.suite import collect, run_check
    from twin.study import BackendError
    from twin.study.progress import StudyProgress

    if args.max_push:
        return cmd_max_push(args)
    for flag in ("controller", "sensors"):
        if len(getattr(args, flag) or ()) > 1:
            print(f"twin: error: --{flag}: give it once (several only with --max-push)",
                  file=sys.stderr)
            return EXIT_INPUT
    cases, skipped = collect(args.paths, controller=(args.controller or ["lqr"])[0],
                             sensors=(args.sensors or ["gy86"])[0], seconds=args.seconds)
    progress = StudyProgress(enabled=not args.no_progress, label="check")
    try:
        result = run_check(cases, params_file=args.params, backend=_backend(args),
                           baseline=args.baseline, margin=args.margin, progress=progress,
                           skipped=skipped)
    except BackendError as exc:
        print(f"twin: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / RESULTS).write_text(json.dumps(result.as_json(), indent=1) + "\n",
                               encoding="utf-8")
    if args.junit:
        write_junit(result, args.junit)
    if args.json:
        print(json.dumps(result.as_json()))
    else:
        print("\n".join(format_lines(result)))
    if any(o.status == "error" for o in result.outcomes):
        return EXIT_SIM
    return EXIT_OK if result.ok else EXIT_FAILED
