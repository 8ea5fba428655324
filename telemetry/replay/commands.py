"""The ``telemetry replay`` and ``telemetry fit`` subcommands (thin: parse, call, print).

Exit codes (on top of :mod:`telemetry.cli`'s): 0 every threshold passed (or the fit
converged), 4 at least one threshold failed, 2 unusable input, parameter or threshold
file.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from typing import Any

from twin.argtypes import int_in

EXIT_THRESHOLD = 4
"""Replay ran, and at least one threshold failed."""


def _params(path: str | None) -> Any:
    from telemetry.cli import CliError
    from twin.params import ParameterError, Params, load_params

    if path is None:
        return Params()
    try:
        return load_params(path)
    except ParameterError as exc:  # its message names the file already
        raise CliError(str(exc)) from None
    except (OSError, ValueError) as exc:
        raise CliError(f"{path}: {exc}") from None


def _log(path: str, columns: str | None) -> Any:
    from telemetry.api import open_log
    from telemetry.cli import CliError
    from telemetry.sources import InputError

    try:
        return open_log(path, columns=columns)
    except InputError as exc:
        raise CliError(str(exc)) from None


def cmd_replay(args: argparse.Namespace) -> int:
    from telemetry.api import replay
    from telemetry.cli import CliError
    from telemetry.replay import ReplayError, ThresholdError, load_thresholds

    try:
        thresholds = load_thresholds(args.thresholds)
    except ThresholdError as exc:
        raise CliError(str(exc)) from None
    params = _params(args.params)
    if args.gui:  # before the replay's work, not after it
        from telemetry.replay.gui import check_display
        from twin.simulation import DisplayError

        try:
            check_display()
        except DisplayError as exc:
            raise CliError(str(exc)) from None
    log = _log(args.log, args.columns)
    from twin.progressbar import progress_bar

    try:
        with progress_bar(None, desc="replay", unit="window",
                          enabled=not args.no_progress) as bar, warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # non-finite: reported as metrics

            def advance(done: int, total: int) -> None:
                bar.total = total
                bar.update(done - bar.n)

            result = replay(log, args.mode, params, thresholds=thresholds,
                            apply_lag=args.apply_lag, max_windows=args.max_windows,
                            controller=args.controller, start_s=args.start, end_s=args.end,
                            reference=args.reference,
                            on_window=None if bar.disable else advance)
    except ReplayError as exc:
        raise CliError(str(exc)) from None
    try:
        window = None
        if args.gui:
            from telemetry.replay.gui import check_window

            window = check_window(result.result, args.ghost)
        result.write_report(args.out, ghost=args.ghost, params=params)
    except ValueError as exc:  # a ghost or gui window without rows: checked before writing
        raise CliError(str(exc)) from None
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        verdict = "passed" if result.passed else f"FAILED {len(result.failed)} thresholds"
        print(f"replay {args.mode}: {verdict}; report {args.out}/report.html", file=sys.stderr)
        for note in result.notes:
            print(f"  {note}", file=sys.stderr)
        for m in result.failed[:20]:
            op = ">=" if m.at_least else "<="
            print(f"  FAIL {m.name} = {m.value:.4g} {m.unit} (threshold {op} {m.threshold:g})",
                  file=sys.stderr)
    if window is not None:
        _watch(result, window, params)
    return 0 if result.passed else EXIT_THRESHOLD


def _watch(result: Any, window: tuple[float, float], params: Any) -> None:
    """``--gui``: the window watched until ``q``, Ctrl-C (which ends the watching, not
    the command) or the window's close."""
    import signal

    from telemetry.cli import CliError
    from twin.simulation import DisplayError

    # set explicitly: a process started in the background by a non-interactive shell
    # inherits SIGINT ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    print(f"replay --gui: watching {window[0]:g}-{window[1]:g} s in PyBullet's window "
          "(q or Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        result.watch(window, params)
    except DisplayError as exc:
        raise CliError(str(exc)) from None


def list_fittable(params: Any, as_json: bool) -> None:
    """Print every fittable parameter: name, nominal value, unit, meaning."""
    from telemetry.fit import fittable

    infos = fittable(params)
    if as_json:
        print(json.dumps({i.name: {"nominal": i.value, "unit": i.unit, "doc": i.doc,
                                   "source": i.source} for i in infos}))
        return
    width = max(len(i.name) for i in infos)
    for i in infos:
        print(f"{i.name:<{width}}  {i.value:<9.6g} {i.unit:<10} {i.doc}")


def cmd_fit(args: argparse.Namespace) -> int:
    from pathlib import Path

    from telemetry.api import fit
    from telemetry.cli import CliError
    from telemetry.fit import FitError
    from twin.progressbar import progress_bar

    params = _params(args.params)
    if args.list:
        list_fittable(params, args.json)
        return 0
    if args.log is None:
        raise CliError("fit: a LOG is needed (or --list)")
    log = _log(args.log, args.columns)
    try:
        with progress_bar(None, desc="fit", unit="evaluation",
                          enabled=not args.no_progress) as bar, warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # non-finite values are reported
            result = fit(log, args.free, params, method=args.method, windows=args.windows,
                         horizon_ms=args.horizon_ms, reference=args.reference,
                         on_evaluation=None if bar.disable else lambda n: bar.update(1))
    except FitError as exc:
        raise CliError(str(exc)) from None
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(result.to_toml(), encoding="utf-8")
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        for e in result.estimates:
            low, high = e.ci95
            print(f"{e.name} = {e.value:.6g} +- {e.stderr:.2g} {e.unit}, 95 % "
                  f"[{low:.6g}, {high:.6g}]  (nominal {e.nominal:.6g}; {e.method})")
        for note in result.notes:
            print(f"  {note}", file=sys.stderr)
        for warning in result.warnings:
            print(f"  WARNING {warning}", file=sys.stderr)
        done = (f"cost {result.cost_nominal:.4g} -> {result.cost:.4g}, "
                f"{result.evaluations} evaluations" if result.evaluations else
                f"{result.message}")
        print(f"fit: {done}, {result.wall_s:.1f} s; wrote {out}", file=sys.stderr)
    return 0


def add_commands(sub: Any) -> None:
    """Register ``replay`` and ``fit`` on the ``telemetry`` subparsers."""
    from telemetry.fit import BALANCE_FREE, DEFAULT_FREE, METHODS
    from telemetry.replay.reference import REFERENCES
    from telemetry.replay.result import MODES

    rp = sub.add_parser("replay", help="replay a log against the twin and compare")
    rp.add_argument("log", help="journal, raw stream, run-log CSV or Parquet")
    rp.add_argument("--mode", choices=MODES, required=True)
    rp.add_argument("--no-progress", action="store_true",
                    help="no progress bar on stderr (there is none unless it is a terminal)")
    rp.add_argument("--out", required=True, help="report directory")
    rp.add_argument("--columns", help="TOML column map for a printf-CSV log (its [sensors] "
                    "facts apply to any log)")
    rp.add_argument("--params", help="twin parameter TOML (default: Table I)")
    rp.add_argument("--thresholds", help="TOML [thresholds] overrides (docs/replay.md)")
    rp.add_argument("--controller", default="lqr", help="twin controller (estimator, "
                    "closed-loop modes)")
    rp.add_argument("--apply-lag", action="store_true",
                    help="plant: delay the duties by the estimated lag")
    rp.add_argument("--max-windows", type=int_in(1, 1_000_000), default=None,
                    help="plant: at most N windows")
    rp.add_argument("--start", type=float, default=None, metavar="S",
                    help="replay from S seconds after the log's first row")
    rp.add_argument("--end", type=float, default=None, metavar="S",
                    help="replay up to S seconds after the log's first row")
    rp.add_argument("--reference", choices=REFERENCES, default="auto",
                    help="plant: state to restart from and score against (auto: the true "
                    "state, else the smoothed one)")
    rp.add_argument("--ghost", nargs=2, type=float, default=None, metavar=("START", "END"),
                    help="also animate this window [s] as ghost.gif: the logged robot's "
                    "rebuilt attitude as a ghost beside the twin")
    rp.add_argument("--gui", action="store_true",
                    help="then watch the --ghost window (default: the first 5 s) in "
                    "PyBullet's window, in real time, looped until q or Ctrl-C (needs a "
                    "display)")
    rp.add_argument("--json", action="store_true", help="print the result as one JSON object")
    rp.set_defaults(func=cmd_replay)

    ft = sub.add_parser("fit", help="fit physical parameters to a log (least squares)")
    ft.add_argument("log", nargs="?")
    ft.add_argument("--list", action="store_true",
                    help="list the fittable parameters (name, nominal, unit, meaning)")
    ft.add_argument("--free", nargs="+", metavar="NAME",
                    help=f"dotted parameter names (default: {' '.join(DEFAULT_FREE)}; "
                    f"with --method balance: {' '.join(BALANCE_FREE)})")
    ft.add_argument("--columns", help="TOML column map for a printf-CSV log")
    ft.add_argument("--params", help="nominal parameter TOML (default: Table I)")
    ft.add_argument("--out", default="runs/fit/params.toml",
                    help="fitted parameter TOML (default runs/fit/params.toml)")
    ft.add_argument("--method", choices=METHODS, default="auto",
                    help="auto (default): robot.rw_inertia and motor_rw.viscous_friction "
                    "from the reaction wheel's momentum balance (encoder, gyro, duties, "
                    "battery; no body parameter enters), the other free parameters by "
                    "the prediction fit with those applied; balance: only those two; "
                    "prediction: every free parameter by least squares over plant-replay "
                    "windows (docs/fitting.md)")
    ft.add_argument("--windows", type=int_in(3, 1_000_000), default=90,
                    help="plant-replay windows (at least 3)")
    ft.add_argument("--horizon-ms", type=int_in(1, 3_600_000), default=100,
                    help="window length [ms], at least one control period")
    ft.add_argument("--reference", choices=REFERENCES, default="auto",
                    help="state the windows start from and are scored on (as replay's)")
    ft.add_argument("--json", action="store_true")
    ft.add_argument("--no-progress", action="store_true",
                    help="no progress bar on stderr (there is none unless it is a terminal)")
    ft.set_defaults(func=cmd_fit)
