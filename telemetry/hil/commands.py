"""The ``hil`` command (``telemetry hil``, also reachable as ``twin hil``).

Exit codes are those of ``twin simulate`` plus one: 0 balanced, 1 fell, 2 bad input (a
parameter or scenario file, a port that cannot be opened, a program that cannot start),
3 simulation failed, 5 the firmware crashed, stopped answering or sent a malformed or
wrong command (named in one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from twin.argtypes import float_in, int_in

EXIT_OK, EXIT_FELL, EXIT_INPUT, EXIT_SIM, EXIT_FIRMWARE = 0, 1, 2, 3, 5


def add_commands(sub: Any) -> None:
    """Register ``hil`` on an argparse sub-parser collection."""
    hil = sub.add_parser("hil", help="the twin as the plant of a firmware in the loop "
                         "(docs/hil.md)")
    add_arguments(hil)
    hil.set_defaults(func=cmd_hil)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The ``hil`` options."""
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--exec", metavar='"PROGRAM ARGS {port}"', dest="program",
                       help="start a host-built firmware on a new pseudo-terminal ({port} "
                            "becomes its path) and run in lockstep")
    where.add_argument("--port", metavar="DEV", help="a board on this serial device, in "
                       "real time")
    ap.add_argument("--baud", type=int_in(1, 100_000_000), default=921600,
                    help="with --port (default 921600)")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time [s]")
    ap.add_argument("--scenario", metavar="FILE.toml", help="initial condition and impulses")
    ap.add_argument("--params", metavar="FILE.toml", help="parameter overrides")
    ap.add_argument("--seed", type=int, default=0, help="run seed (sensor model)")
    ap.add_argument("--out", default="runs/hil", help="output folder (default runs/hil)")
    ap.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    ap.add_argument("--no-progress", action="store_true",
                    help="no progress bar on stderr (there is none unless it is a terminal)")
    ap.add_argument("--timeout", type=float_in(0.0, 3600.0, low_inclusive=False), default=10.0,
                    help="lockstep: longest wait for one command, wall time [s] (default 10)")
    ap.add_argument("--hold", type=int_in(0, 1_000_000), default=5,
                    help="real time: periods the last command is held before the motors "
                         "are switched off (default 5)")


def _fail(message: str, code: int) -> int:
    print(f"hil: {message}", file=sys.stderr)
    return code


def cmd_hil(args: argparse.Namespace) -> int:
    """Run one firmware-in-the-loop run; write run.csv, summary.json and hil.tlmj."""
    from telemetry.hil.link import ExecLink, LinkError, SerialLink
    from telemetry.hil.runner import run_hil
    from twin.limits import check_scenario, check_seconds, check_seed
    from twin.loop import paper_scenario
    from twin.metrics import format_summary, summarize
    from twin.params import ParameterError, load_params
    from twin.progressbar import progress_bar
    from twin.runlog import write_csv
    from twin.scenario import load_scenario
    from twin.simulation import SimulationError

    if not 0 < args.seconds < float("inf"):
        return _fail(f"--seconds must be a positive number, got {args.seconds}", EXIT_INPUT)
    try:
        params = load_params(args.params)
        scenario = load_scenario(args.scenario) if args.scenario else paper_scenario()
        seconds = check_seconds(
            scenario.duration if scenario.duration is not None else args.seconds, params)
        check_scenario(scenario, params, seconds)
        check_seed(args.seed)
    except (ParameterError, OSError) as exc:
        return _fail(f"error: {exc}", EXIT_INPUT)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        if args.program:
            link = ExecLink(args.program, out / "firmware.log")
            mode = "lockstep"
        else:
            link = SerialLink(args.port, args.baud)
            mode = "realtime"
    except LinkError as exc:
        return _fail(str(exc), EXIT_INPUT)
    steps = round(seconds * 1e6 / params.timing.control_dt_us)
    try:
        with progress_bar(steps, desc=f"hil {mode}", unit="step",
                          enabled=not args.no_progress) as bar:
            result = run_hil(link, out / "hil.tlmj", params, seconds=seconds,
                             seed=args.seed, scenario=scenario, mode=mode,
                             timeout_s=args.timeout, hold_periods=args.hold,
                             on_row=None if bar.disable else lambda _: bar.update(1))
    except SimulationError as exc:
        return _fail(f"simulation failed: {exc}", EXIT_SIM)
    summary = _summary(result, summarize, args, scenario)
    log_path = out / "run.csv"
    write_csv(result.rows, log_path)
    summary["log"] = str(log_path)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary) if len(result.rows) else "no run frames")
        h = summary["hil"]
        print(f"  hil {h['mode']}: {h['frames']} frames, {h['commands']} commands, "
              f"{h['late']} late, {h['missing']} missing; wrote {log_path} and "
              f"{result.journal}")
    if result.fault is not None:
        return _fail(result.fault, EXIT_FIRMWARE)
    return EXIT_FELL if result.fell else EXIT_OK


def _summary(result: Any, summarize: Any, args: argparse.Namespace,
             scenario: Any) -> dict[str, Any]:
    """``twin simulate``'s summary plus the ``hil`` statistics, the fault and the journal."""
    summary = summarize(result.rows, fell=result.fell, seconds=result.seconds,
                        rt_factor=result.rt_factor, params=result.params,
                        disturbances=scenario.disturbance_starts)
    summary.update({"controller": "firmware", "seed": args.seed, "sensors": "gy86",
                    "scenario": scenario.name, "hil": result.stats.to_json(),
                    "fault": result.fault, "journal": str(result.journal)})
    return summary
