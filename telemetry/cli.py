"""The telemetry command: emulate, record, decode, info, columns, export, ports, replay, fit, hil.

Each subcommand parses its arguments and calls one library function. Exit codes
(:data:`EXIT_CODES`, the README's table): 0 success, 1 the input held no usable frame,
2 usage error or unusable input file, 3 a serial port or device problem, 4 a replay
threshold failed (:mod:`telemetry.replay.commands`), 5 the firmware in the loop failed
(``hil``, whose 1 and 3 are ``twin simulate``'s: fell, simulation failed), 70 an
unexpected error (a bug: one line; ``--debug`` shows the traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np

from twin.argtypes import OneLineParser, float_in, int_in, unexpected_error_line
from twin.limits import MAX_SECONDS, MAX_SEED

if TYPE_CHECKING:
    from telemetry.csvlog import ColumnMap

EXIT_OK, EXIT_NO_FRAMES, EXIT_INPUT, EXIT_PORT = 0, 1, 2, 3
EXIT_THRESHOLD, EXIT_FIRMWARE, EXIT_INTERNAL, EXIT_INTERRUPTED = 4, 5, 70, 130
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success; for hil, the robot balanced",
    EXIT_NO_FRAMES: "the input held no decodable frame; for hil, the robot fell",
    EXIT_INPUT: "bad input: an argument, an unusable file, a column map or parameter file",
    EXIT_PORT: "a serial port or device problem; for hil, the simulation failed",
    EXIT_THRESHOLD: "replay: a threshold failed",
    EXIT_FIRMWARE: "hil: the firmware in the loop failed",
    EXIT_INTERNAL: "an unexpected error (a bug): one line; rerun with --debug for the "
                   "traceback",
    EXIT_INTERRUPTED: ("interrupted (Ctrl-C); for record, only before the journal is open "
                       "(once it is, Ctrl-C is how a recording ends: journal closed, exit 0)"),
}
"""Every exit code of ``telemetry`` and its meaning (kept equal to the README's table by a
test)."""

MAX_RECORD_SECONDS = 7 * 24 * 3600.0
"""Longest ``record --seconds`` [s]: a week (without it, a recording runs until stopped)."""


class CliError(Exception):
    """One line for stderr, and an exit code."""

    def __init__(self, message: str, code: int = EXIT_INPUT) -> None:
        super().__init__(message)
        self.code = code


def _rows(source: str, seconds: float, seed: int) -> Iterator[np.void]:
    if source == "synthetic":
        from telemetry import synthetic

        return synthetic.stream(seconds, seed)
    from twin.loop import stream

    return stream(None, seconds=seconds, seed=seed)


def cmd_emulate(args: argparse.Namespace) -> int:
    from telemetry import emulator

    try:
        faults = emulator.Faults(args.corrupt_rate, args.drop_rate, args.disconnect_every,
                                 args.disconnect_for)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    link = emulator.Link(baud=args.baud, tx_buffer=args.tx_buffer)
    calibration = None
    if args.source == "twin":
        from telemetry.replay.calibration import twin_calibration
        from twin.params import Params

        cal = twin_calibration(Params(), args.seed)
        calibration = (cal.level_offset, cal.gyro_offset)
    header = emulator.header_from_twin(calibration=calibration)
    rows = _rows(args.source, args.seconds, args.seed)
    sink: emulator.Sink
    if args.out:
        sink = emulator.FileSink(args.out)
    elif args.port:
        try:
            sink = emulator.SerialSink(args.port, args.baud)
        except Exception as exc:
            raise CliError(f"{args.port}: cannot open: {exc}", EXIT_PORT) from None
    else:
        def announce(path: str) -> None:
            print(path, flush=True)

        sink = emulator.PtySink(link=args.link, on_open=announce)
    fw, ps = emulator.emulate(rows, sink, header=header, link=link, faults=faults,
                              seed=args.seed, speed=0.0 if args.out else args.speed,
                              start_delay=0.0 if args.out else args.wait)
    print(f"emulate: {fw.samples} samples, {fw.headers} headers, {fw.tx_drops} tx drops, "
          f"{ps.bytes} bytes, {ps.disconnects} disconnects, {ps.wall_s:.2f} s",
          file=sys.stderr)
    return EXIT_OK


def _stop_on_signals() -> None:
    """Ctrl-C and SIGTERM end a recording cleanly (KeyboardInterrupt in the main thread).

    SIGINT is set explicitly because a process started in the background by a
    non-interactive shell inherits it ignored.
    """

    def interrupt(signum: int, frame: object) -> None:
        del signum, frame
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, interrupt)


def cmd_record(args: argparse.Namespace) -> int:
    from telemetry import recorder

    overwrite = sys.stderr.isatty()  # on a pipe or file: one status line per update

    def show(st: recorder.RecordStatus) -> None:
        if not args.quiet:
            print(("\r" if overwrite else "") + st.line(), end="" if overwrite else "\n",
                  file=sys.stderr, flush=True)

    stop = threading.Event()
    _stop_on_signals()
    try:
        recorder.record(args.port, args.baud, args.out, seconds=args.seconds,
                        stop=stop.is_set, on_status=show)  # shows the final figures too
    except recorder.PortError as exc:
        raise CliError(str(exc), EXIT_PORT) from None
    except KeyboardInterrupt:
        print(("\n" if overwrite and not args.quiet else "")
              + "record: interrupted, journal closed", file=sys.stderr)
        return EXIT_OK
    if not args.quiet and overwrite:
        print(file=sys.stderr)  # end the overwritten status line
    return EXIT_OK


def _column_map(path: str | None) -> ColumnMap | None:
    if path is None:
        return None
    from telemetry.csvlog import CsvMapError, load_column_map

    try:
        return load_column_map(path)
    except (CsvMapError, OSError) as exc:
        raise CliError(str(exc)) from None


def cmd_decode(args: argparse.Namespace) -> int:
    from telemetry.output import OutputError, TableWriter
    from telemetry.sources import InputError, decode_file
    from twin.progressbar import progress_bar

    cmap = _column_map(args.columns)
    try:
        writer = TableWriter(args.output)
    except (OutputError, OSError) as exc:
        raise CliError(str(exc)) from None
    def write(rows: np.ndarray) -> None:
        writer.write(rows)
        bar.update(len(rows))

    try:
        with progress_bar(None, desc="decode", unit="row",
                          enabled=not args.no_progress) as bar:
            result = decode_file(args.file, column_map=cmap, on_rows=write)
    except InputError as exc:
        writer.abort()
        raise CliError(str(exc)) from None
    if writer.rows == 0:
        writer.abort()
        raise CliError(f"{args.file}: no decodable sample frames", EXIT_NO_FRAMES)
    writer.close()
    s = result.to_json()
    print(f"decode: {writer.rows} rows -> {args.output} ({s.get('rejected_frames', 0)} "
          f"rejected frames, {s['dropped_frames']} dropped)", file=sys.stderr)
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    from telemetry.info import format_info
    from telemetry.sources import InputError, decode_file

    cmap = _column_map(args.columns)
    try:
        result = decode_file(args.file, column_map=cmap, keep_rows=False)
    except InputError as exc:
        raise CliError(str(exc)) from None
    report = result.to_json()
    print(json.dumps(report, indent=2) if args.json else format_info(report))
    if result.frames == 0:
        print(f"info: {args.file}: no decodable frames", file=sys.stderr)
        return EXIT_NO_FRAMES
    return EXIT_OK


def cmd_columns(args: argparse.Namespace) -> int:
    from pathlib import Path

    from telemetry.mapdraft import draft_column_map
    from telemetry.sources import InputError

    out = Path(args.output) if args.output else None
    if out is not None and out.exists() and not args.force:
        raise CliError(f"{out}: exists (--force replaces it)")
    try:
        draft = draft_column_map(args.file)
    except InputError as exc:
        raise CliError(str(exc)) from None
    text = draft.to_toml()
    if out is None:
        sys.stdout.write(text)
        return EXIT_OK
    out.write_text(text, encoding="utf-8")
    placed = sum(c.target is not None for c in draft.columns)
    print(f"columns: {placed} of {len(draft.columns)} "
          f"columns mapped -> {out} (a draft: check every guess, the signs and "
          "[sensors])", file=sys.stderr)
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from telemetry.export import ExportError, export_log, output_format
    from telemetry.sources import InputError

    cmap = _column_map(args.columns)
    try:
        fmt = output_format(args.output, args.format)
        stats = export_log(args.file, args.output, fmt, column_map=cmap,
                           replay_dir=args.replay)
    except (ExportError, InputError) as exc:
        raise CliError(str(exc)) from None
    print(f"export: {stats.rows} rows -> {stats.path} ({fmt}: "
          + ", ".join(f"{k} {v}" for k, v in stats.channels.items()) + ")", file=sys.stderr)
    return EXIT_OK


def cmd_ports(args: argparse.Namespace) -> int:
    from telemetry.recorder import list_ports

    ports = list_ports()
    if args.json:
        print(json.dumps(ports, indent=2))
    elif not ports:
        print("no serial ports found", file=sys.stderr)
    for p in [] if args.json else ports:
        print(f"{p['device']}\t{p['description']}\t{p['hwid']}")
    return EXIT_OK


def parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="telemetry", description=__doc__.splitlines()[0])
    ap.add_argument("--debug", action="store_true",
                    help="show the traceback of an unexpected error")
    sub = ap.add_subparsers(dest="command", required=True)

    em = sub.add_parser("emulate", help="stream the twin as the robot would")
    where = em.add_mutually_exclusive_group()
    where.add_argument("--out", help="write the byte stream to FILE as fast as possible")
    where.add_argument("--port", help="write to this serial device (default: a new pty)")
    em.add_argument("--link", help="keep this symlink pointing at the pty (survives disconnects)")
    em.add_argument("--seconds", type=float_in(0.0, MAX_SECONDS, low_inclusive=False),
                    required=True, help=f"simulated seconds (at most {MAX_SECONDS:g})")
    em.add_argument("--seed", type=int_in(0, MAX_SEED), default=0)
    em.add_argument("--baud", type=int_in(1, 100_000_000), default=115200,
                    help="default 115200")
    em.add_argument("--speed", type=float_in(0.0, 1e6), default=1.0,
                    help="stream time per wall time; 0 = as fast as the baud allows")
    em.add_argument("--wait", type=float_in(0.0, 3600.0), default=0.0,
                    help="seconds to wait after opening the port before streaming")
    em.add_argument("--tx-buffer", type=int_in(1, 1 << 24), default=1024,
                    help="firmware TX buffer [bytes]")
    em.add_argument("--source", choices=("twin", "synthetic"), default="twin",
                    help="rows from the PyBullet twin (default) or synthetic test data")
    em.add_argument("--corrupt-rate", type=float_in(0.0, 1.0), default=0.0,
                    help="bit flips per byte")
    em.add_argument("--drop-rate", type=float_in(0.0, 1.0), default=0.0, help="lost bytes per byte")
    em.add_argument("--disconnect-every", type=float_in(0.0, 1e6), default=0.0,
                    help="mean seconds between disconnects (0: none)")
    em.add_argument("--disconnect-for", type=float_in(0.0, 3600.0), default=0.5,
                    help="disconnect length [s]")
    em.set_defaults(func=cmd_emulate)

    rec = sub.add_parser("record", help="record a serial port into a raw journal")
    rec.add_argument("--port", required=True, help="device path or pyserial URL")
    rec.add_argument("--baud", type=int_in(1, 100_000_000), default=115200,
                     help="default 115200")
    rec.add_argument("--out", required=True, help="journal file (appended if it exists)")
    rec.add_argument("--seconds", type=float_in(0.0, MAX_RECORD_SECONDS, low_inclusive=False),
                     default=None, help="stop after this long (at most a week)")
    rec.add_argument("--quiet", action="store_true", help="no status line")
    rec.set_defaults(func=cmd_record)

    de = sub.add_parser("decode", help="decode a journal, raw stream or CSV into a run log")
    de.add_argument("file")
    de.add_argument("-o", "--output", required=True, help="OUT.csv or OUT.parquet")
    de.add_argument("--columns", help="TOML column map for a printf-CSV log")
    de.add_argument("--no-progress", action="store_true",
                    help="no progress bar on stderr (there is none unless it is a terminal)")
    de.set_defaults(func=cmd_decode)

    inf = sub.add_parser("info", help="frames, duration, rate, errors of a log")
    inf.add_argument("file")
    inf.add_argument("--json", action="store_true")
    inf.add_argument("--columns", help="TOML column map for a printf-CSV log")
    inf.set_defaults(func=cmd_info)

    co = sub.add_parser("columns", help="draft the column map a printf-CSV log needs")
    co.add_argument("file")
    co.add_argument("-o", "--output", help="write MAP.toml (default: stdout)")
    co.add_argument("--force", action="store_true", help="replace an existing --output")
    co.set_defaults(func=cmd_columns)

    ex = sub.add_parser("export", help="a log as MCAP (Foxglove) or PlotJuggler CSV")
    ex.add_argument("file")
    ex.add_argument("-o", "--output", required=True, help="OUT.mcap or OUT.csv")
    ex.add_argument("--format", choices=("mcap", "plotjuggler"),
                    help="default: the output's extension (.mcap: mcap, .csv: plotjuggler)")
    ex.add_argument("--columns", help="TOML column map for a printf-CSV log")
    ex.add_argument("--replay", metavar="DIR",
                    help="a telemetry replay --out folder: its aligned table as /replay (mcap)")
    ex.set_defaults(func=cmd_export)

    po = sub.add_parser("ports", help="list serial ports")
    po.add_argument("--json", action="store_true")
    po.set_defaults(func=cmd_ports)

    from telemetry.replay.commands import add_commands  # replay, fit

    add_commands(sub)
    from telemetry.hil.commands import add_commands as add_hil

    add_hil(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``telemetry`` console script."""
    try:
        args = parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, already printed)
        return int(exc.code or 0)
    try:
        return int(args.func(args))
    except CliError as exc:
        print(f"telemetry {args.command}: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        print(f"telemetry {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
    except (OSError, ValueError) as exc:  # bad files, bad option values: one line
        print(f"telemetry {args.command}: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:
        if args.debug:
            raise
        print(unexpected_error_line(f"telemetry {args.command}", exc), file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())

