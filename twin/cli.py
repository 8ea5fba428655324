"""``twin`` command line: simulate, model, urdf, study, check, hil; each parses and calls the
library.

Exit codes (:data:`EXIT_CODES`, the README's table): 0 success (and, for ``simulate``,
balanced); 1 the robot fell; 2 bad input (arguments, parameter or scenario files); 3 the
simulation failed (non-finite state); 4 (``check``) an expectation failed
(:mod:`twin.check.cli`); 5 (``hil``) the firmware in the loop failed; 70 an unexpected
error (a bug: one line, and ``--debug`` shows the traceback).

``twin hil`` is the ``telemetry`` package's ``hil`` command: firmware in the loop speaks
the telemetry wire format and writes its journal, and ``twin`` never imports
``telemetry``. So ``twin hil ARGS`` replaces this process by ``python -m telemetry hil
ARGS`` (the same arguments, output and exit code; docs/hil.md).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from twin.argtypes import OneLineParser, finite_float, int_in, unexpected_error_line
from twin.limits import MAX_SEED
from twin.params import ParameterError, Params, load_params
from twin.progressbar import progress_bar
from twin.simulation import DisplayError, SimulationError
from twin.video import VideoError

EXIT_OK, EXIT_FELL, EXIT_INPUT, EXIT_SIM = 0, 1, 2, 3
EXIT_CHECK_FAILED, EXIT_FIRMWARE, EXIT_INTERNAL, EXIT_INTERRUPTED = 4, 5, 70, 130
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success; for simulate and hil, the robot balanced",
    EXIT_FELL: "the robot fell",
    EXIT_INPUT: "bad input: an argument, a parameter, scenario or study file, a path",
    EXIT_SIM: "the simulation failed (non-finite state)",
    EXIT_CHECK_FAILED: "check: an expectation failed or regressed",
    EXIT_FIRMWARE: "hil: the firmware in the loop failed",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C)",
    EXIT_INTERNAL: "an unexpected error (a bug): one line; rerun with --debug for the "
                   "traceback",
}
"""Every exit code of ``twin`` and its meaning (kept equal to the README's table by a
test)."""
CONTROLLERS = ("lqr", "pid", "survey-lqr")
SENSOR_MODES = ("gy86", "ideal", "truth")


def _params(args: argparse.Namespace) -> Params:
    return load_params(args.params)


def _real_time_pacer() -> Callable[[Any], None]:
    """Sleep so that rows come no faster than simulated time (for watching ``--gui``)."""
    start = time.monotonic()

    def pace(row: Any) -> None:
        ahead = row["t_us"] * 1e-6 - (time.monotonic() - start)
        if ahead > 0:
            time.sleep(ahead)

    return pace


def _counter(bar: Any) -> Callable[[Any], None]:
    """Count each logged row on a progress bar."""

    def count(row: Any) -> None:
        del row
        bar.update(1)

    return count


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run the closed loop, print a summary, write the run log and the plot."""
    from twin.api import simulate
    from twin.loop import paper_scenario
    from twin.metrics import format_summary
    from twin.scenario import load_scenario

    params = _params(args)
    if args.video:
        from twin.video import check_video_path

        check_video_path(args.video)  # a wrong name fails before the run, not after it
    if args.scenario:
        scenario = load_scenario(args.scenario)
    else:
        from twin.limits import check_angle

        check_angle(args.roll0, params, "--roll0")
        check_angle(args.pitch0, params, "--pitch0")
        scenario = paper_scenario(args.roll0, args.pitch0)
    seconds = scenario.duration if scenario.duration is not None else args.seconds
    steps = round(seconds * 1e6 / params.timing.control_dt_us)
    with progress_bar(steps, desc="simulate", unit="step",
                      enabled=not (args.no_progress or args.gui)) as bar:
        on_row = _real_time_pacer() if args.gui else None if bar.disable else _counter(bar)
        run = simulate(params, scenario=scenario, seconds=seconds, seed=args.seed,
                       controller=args.controller, sensors=args.sensors, gui=args.gui,
                       on_row=on_row)
    summary = run.summary()
    out = Path(args.out)
    summary["log"] = str(run.to_csv(out / "run.csv"))
    if not args.no_plot:
        summary["plot"] = str(run.plot(out / "run.png"))
    if args.video:
        from twin.video import write_video

        summary["video"] = str(write_video(run.table, args.video, run.params))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
        plot = f" and {summary['plot']}" if "plot" in summary else ""
        video = f" and {summary['video']}" if "video" in summary else ""
        print(f"  wrote {summary['log']}{plot}{video}")
    return EXIT_FELL if run.fell else EXIT_OK


def cmd_model(args: argparse.Namespace) -> int:
    """Print the paper's, derived and identified linear models."""
    from twin.model_report import comparison_markdown, format_tables, model_summary

    params = _params(args)
    if args.markdown:
        path = Path(args.markdown)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(comparison_markdown(params), encoding="utf-8")
        print(f"wrote {path}")
        return EXIT_OK
    summary = model_summary(params, identify=not args.no_identify)
    print(json.dumps(summary) if args.json else format_tables(summary))
    return EXIT_OK


def cmd_urdf(args: argparse.Namespace) -> int:
    """Write the URDF of the parameters (default ``unicycle.urdf`` in the current folder)."""
    from twin.urdf import write_urdf

    path = write_urdf(args.out, _params(args))
    print(f"wrote {path}")
    return EXIT_OK


def cmd_study(args: argparse.Namespace) -> int:
    """Run a what-if study (docs/studies.md); exit 0 unless the spec or folder is bad."""
    import os

    from twin.study import BackendError, JournalError, SpecError, load_spec, make_backend
    from twin.study.progress import StudyProgress
    from twin.study.runner import run_study

    try:
        spec = load_spec(args.spec)
        workers = args.workers or (2 if args.dask == "local" else os.cpu_count() or 1)
        progress = StudyProgress(enabled=not args.no_progress)
        result = run_study(spec, args.out, backend=make_backend(workers, args.dask),
                           resume=args.resume, progress=progress, plots=not args.no_plot)
    except (SpecError, JournalError, BackendError) as exc:
        print(f"twin: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    if args.json:
        print(json.dumps(result.as_json()))
    else:
        print(f"{result.runs} runs ({result.skipped} resumed, {result.failed} failed) in "
              f"{result.seconds:.1f} s: wrote {result.table} and {result.summary}")
    return EXIT_OK


def cmd_hil(args: argparse.Namespace) -> int:
    """Hand over to ``telemetry hil`` (module docstring)."""
    return exec_hil(args.rest)


def exec_hil(rest: Sequence[str]) -> int:
    """Replace this process by ``python -m telemetry hil REST``: exec, so nothing of the
    telemetry package is imported here. Returns only if the exec fails."""
    import os

    argv = [sys.executable, "-m", "telemetry", "hil", *rest]
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execv(sys.executable, argv)
    except OSError as exc:  # pragma: no cover - the interpreter itself is missing
        print(f"twin hil: cannot run {sys.executable}: {exc}", file=sys.stderr)
    return EXIT_INPUT


def _positive_seconds(text: str) -> float:
    """An argparse type: a finite duration > 0 [s] (its upper bound is the run's:
    :func:`twin.limits.check_seconds`)."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``twin`` argument parser."""
    parser = OneLineParser(
        prog="twin", description="PyBullet digital twin of a reaction-wheel unicycle."
    )
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error")
    sub = parser.add_subparsers(dest="command", required=True)

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--params", metavar="FILE.toml",
                        help="TOML file overriding any subset of the parameters")

    sim = sub.add_parser("simulate", parents=[common],
                         help="run the closed loop (default: the paper's scenario)")
    sim.add_argument("--seconds", type=_positive_seconds, default=10.0,
                     help="simulated time [s]")
    sim.add_argument("--roll0", type=finite_float, default=-5.0,
                     help="initial roll φ0 [deg], inside the fall angle")
    sim.add_argument("--pitch0", type=finite_float, default=5.0,
                     help="initial pitch ψ0 [deg], inside the fall angle")
    sim.add_argument("--seed", type=int_in(0, MAX_SEED), default=0,
                     help="run seed (stochastic parts), 0 to 2^63 - 1")
    sim.add_argument("--controller", choices=CONTROLLERS, default="lqr",
                     help="lqr: the paper's DLQR (default); pid, survey-lqr: the survey's")
    sim.add_argument("--sensors", choices=SENSOR_MODES, default="gy86",
                     help="gy86: MPU-6050 and encoder models (default); ideal: exact "
                          "readings through the estimator; truth: the controller sees the "
                          "true state")
    sim.add_argument("--scenario", metavar="FILE.toml",
                     help="initial condition and impulses (examples/scenarios/); its "
                          "[initial] replaces --roll0/--pitch0, its duration --seconds")
    sim.add_argument("--out", default="runs/latest", help="output folder (default runs/latest)")
    sim.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    sim.add_argument("--no-plot", action="store_true", help="skip the PNG")
    sim.add_argument("--no-progress", action="store_true",
                     help="no progress bar on stderr (there is none unless it is a terminal)")
    sim.add_argument("--video", metavar="FILE",
                     help="also render the run headless to FILE (.gif, or .mp4 with the "
                     "'video' extra): the robot from a following camera beside its tilt")
    sim.add_argument("--gui", action="store_true",
                     help="watch in PyBullet's window, in real time (needs a display): the "
                     "camera on the robot, its tilt and duties shown, the arrow keys push it")
    sim.set_defaults(func=cmd_simulate)

    mod = sub.add_parser("model", parents=[common],
                         help="linear models: paper (eqs. 20-22), derived, identified")
    mod.add_argument("--json", action="store_true", help="print one JSON object")
    mod.add_argument("--no-identify", action="store_true",
                     help="skip identifying the PyBullet twin")
    mod.add_argument("--markdown", metavar="FILE",
                     help="write the paper-vs-derived comparison as Markdown")
    mod.set_defaults(func=cmd_model)

    urdf = sub.add_parser("urdf", parents=[common], help="write the URDF of the parameters")
    urdf.add_argument("--out", default="unicycle.urdf",
                      help="output path (default: unicycle.urdf in the current folder; "
                           "urdf/unicycle.urdf in a checkout is the default parameters')")
    urdf.set_defaults(func=cmd_urdf)

    st = sub.add_parser("study", help="what-if sweeps and Monte Carlo (docs/studies.md)")
    st.add_argument("spec", metavar="SPEC.toml", help="study spec")
    st.add_argument("--out", required=True, metavar="DIR", help="output folder")
    st.add_argument("--workers", type=int_in(1, 1024), metavar="N",
                    help="worker processes (default: all cores; 2 with --dask local)")
    st.add_argument("--dask", metavar="ADDRESS|local",
                    help="run on a Dask scheduler, or 'local' for a LocalCluster")
    st.add_argument("--resume", action="store_true", help="skip runs DIR already has")
    st.add_argument("--json", action="store_true",
                    help='print {"runs": N, "failed": M, "seconds": S}')
    st.add_argument("--no-plot", action="store_true", help="skip the plots")
    st.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    st.set_defaults(func=cmd_study)

    from twin.check.cli import add_parser as add_check_parser

    add_check_parser(sub, common)

    hil = sub.add_parser("hil", add_help=False,
                         help="firmware in the loop: `telemetry hil` (docs/hil.md; "
                              "twin hil --help shows its options)")
    hil.add_argument("rest", nargs=argparse.REMAINDER)
    hil.set_defaults(func=cmd_hil)
    return parser


def run(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the command; errors become one line on stderr and an exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["hil"]:  # every option belongs to telemetry hil, --help included
        return exec_hil(argv[1:])
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, already printed)
        return int(exc.code or 0)
    try:
        return args.func(args)
    except SimulationError as exc:
        print(f"twin: simulation failed: {exc}", file=sys.stderr)
        return EXIT_SIM
    except (ParameterError, DisplayError, OSError, VideoError) as exc:
        print(f"twin: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.debug:
            raise
        print(unexpected_error_line("twin", exc), file=sys.stderr)
        return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> None:
    """Console-script entry point."""
    sys.exit(run(argv))
