"""Load a log for replay: run-log rows, firmware header, and host receive times.

Any file ``telemetry decode`` reads works here (journal, raw stream, run-log CSV), plus a
run-log Parquet file; a printf-CSV log with its column map (:mod:`telemetry.csvlog`),
whose ``[sensors]`` facts the loaded log carries (:attr:`ReplayLog.sensors`). For a
recorder journal each decoded row also gets the host time
[s, UNIX] of the journal record that completed its frame, which is what the clock-drift
fit (:mod:`telemetry.replay.align`) needs; for a journal of text lines (read with a
column map, :mod:`telemetry.textlog`) the time of the record that completed its line.
Decoder rejects are kept as data in ``decode``: replay goes on with the frames that
survived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from telemetry import textlog
from telemetry.csvlog import CalibrationSpec, ColumnMap, CsvMapError, load_column_map
from telemetry.decoder import StreamDecoder
from telemetry.journal import EVENT, JournalSummary, is_journal, read_journal
from telemetry.replay.calibration import Calibration, from_header, from_text
from telemetry.sources import InputError, decode_file
from telemetry.wire import HeaderInfo
from twin import runlog
from twin.params import Params


@dataclass
class ReplayLog:
    """A log ready for replay.

    Attributes
    ----------
    rows
        Run-log table (``twin.runlog.DTYPE``), in logged order.
    host_s
        Host receive time of each row [s, UNIX], or None when the file has none.
    header
        The last firmware header seen, or None.
    decode
        The decoder's statistics (JSON-ready), empty for in-memory tables.
    path
        Where it came from (``"<memory>"`` for tables).
    calibration
        The level calibration the log's estimator used: from the header's parameters
        when it has them (:mod:`telemetry.replay.calibration`), else as given, else None.
    sensors
        The logging robot's sensor facts as dotted parameter names (a column map's
        ``[sensors]``, and the header's encoder resolution), applied to the twin's
        parameters by :meth:`sensor_params`.
    logged
        The run-log columns the source actually carried (a column map's targets), or
        None when every column of the source's schema may hold data
        (:func:`telemetry.replay.rebuild.logged_columns` then looks at the values).
    printed_calibration
        A column map's ``[calibration]`` and the values it read (printed units), or
        None; converted with the replay's parameters by :meth:`calibration_for`.
    resolutions
        Run-log column -> its print step in run-log units (a column map's
        ``resolution``), for the parity gates.
    """

    rows: np.ndarray
    host_s: np.ndarray | None = None
    header: HeaderInfo | None = None
    decode: dict[str, Any] = field(default_factory=dict)
    path: str = "<memory>"
    calibration: Calibration | None = None
    sensors: dict[str, Any] = field(default_factory=dict)
    logged: frozenset[str] | None = None
    printed_calibration: tuple[CalibrationSpec, dict[str, float], str] | None = None
    resolutions: dict[str, float] = field(default_factory=dict)
    calibration_missing: str | None = None
    """Why a column map's ``[calibration]`` gave no values (its banner did not match)."""

    def calibration_for(self, params: Params) -> Calibration | None:
        """The level calibration the log's estimator used, in SI, for ``params`` (the
        gyro scale and mounting convert printed counts): a column map's
        ``[calibration]`` when it gave values (the map wins over a header, as for the
        sensor facts), else :attr:`calibration`."""
        if self.printed_calibration is not None:
            spec, printed, source = self.printed_calibration
            return from_text(spec, printed, params, source)
        return self.calibration

    def __post_init__(self) -> None:
        if self.calibration is None:
            self.calibration = from_header(self.header)
        if self.header is not None:  # the firmware's own word on its encoders
            for key, name in (("enc_cpr_rw", "encoders.rw_counts_per_rev"),
                              ("enc_cpr_whl", "encoders.wheel_counts_per_rev")):
                if key in self.header.params and name not in self.sensors:
                    value = self.header.params[key]
                    if not math.isfinite(value) or value != round(value):
                        raise ValueError(f"the header's {key} is not a whole number of "
                                         f"counts: {value!r}")
                    self.sensors[name] = int(value)

    def sensor_params(self, params: Params) -> tuple[Params, list[str]]:
        """``params`` with this log's sensor facts applied, and one note per fact.

        The facts describe the robot that made the log, so they win over the
        parameters (Table I defaults or a ``--params`` file); a fact that changes a
        value is noted with the value it replaced.

        Raises
        ------
        ParameterError
            A fact the parameters refuse (a header value out of range).
        """
        if not self.sensors:
            return params, []
        flat = params.flat()
        out = params.replace(self.sensors)
        facts = ", ".join(
            f"{k} = {v!r}" + (f" (parameters had {flat[k]!r})" if flat.get(k) != v else "")
            for k, v in self.sensors.items())
        return out, [f"sensors: from the log: {facts}"]

    @property
    def has_truth(self) -> bool:
        """Whether every row has a finite true state (a twin-made log)."""
        x = runlog.states(self.rows, "true")
        return bool(len(x)) and bool(np.all(np.isfinite(x)))

def from_table(rows: np.ndarray, host_s: np.ndarray | None = None,
               calibration: Calibration | None = None) -> ReplayLog:
    """Wrap an in-memory run-log table; ``calibration`` is the level calibration its
    estimator used (for a twin-made table,
    :func:`telemetry.replay.calibration.twin_calibration`)."""
    return ReplayLog(np.asarray(rows), host_s, calibration=calibration)


def load_log(path: str | Path, columns: ColumnMap | str | Path | None = None) -> ReplayLog:
    """Read a log file of any supported kind.

    Parameters
    ----------
    columns
        The column map (parsed, or a TOML path) of a text log (a printf CSV, or a
        journal of text lines); its ``[sensors]`` facts are kept on the log for any
        kind of file.

    Raises
    ------
    InputError
        Missing or unusable file, or one with no decodable sample; an unusable map.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    cmap = _column_map(columns)
    log = _load(path, cmap)
    if cmap is not None:
        apply_column_map(log, cmap)
    if not len(log.rows):
        raise InputError(f"{path}: no decodable sample rows")
    return log


def apply_column_map(log: ReplayLog, cmap: ColumnMap) -> None:
    """Give ``log`` what its column map says beyond the columns: the ``[sensors]``
    facts, the print resolutions, and the level calibration ``[calibration]`` read
    (from ``log.decode["calibration"]``, the decoder's statistics), or why none.

    Raises
    ------
    InputError
        The calibration read holds a NaN or infinite value.
    """
    log.sensors.update(cmap.sensor_overrides)
    log.resolutions.update(cmap.resolutions)
    spec = cmap.calibration
    if spec is None:
        return
    got = log.decode.get("calibration")
    if got is not None:
        line = got.get("line")
        source = f"banner line {line}" if line else "column map"
        bad = [k for k, v in got["printed"].items() if v is None or not math.isfinite(v)]
        if bad:  # a firmware that printed one did not calibrate
            raise InputError(f"{log.path}: the level calibration from the {source} is "
                             f"not a finite number in {', '.join(bad)}")
        log.printed_calibration = (spec, dict(got["printed"]), source)
    elif spec.literal() is not None and spec.banner is None:  # a binary log
        log.printed_calibration = (spec, spec.literal() or {}, "column map")
    else:
        log.calibration_missing = (
            "calibration: the column map's [calibration] banner pattern matched no line "
            "before the header")


def _column_map(columns: ColumnMap | str | Path | None) -> ColumnMap | None:
    if columns is None or isinstance(columns, ColumnMap):
        return columns
    try:
        return load_column_map(columns)
    except (CsvMapError, OSError) as exc:
        raise InputError(str(exc)) from None


def _load(path: Path, cmap: ColumnMap | None) -> ReplayLog:
    if path.suffix.lower() in (".parquet", ".pq"):
        from telemetry.output import read_parquet

        try:
            rows = read_parquet(path)
        except Exception as exc:  # pyarrow raises many kinds; one line for the user
            raise InputError(f"{path}: not a run-log Parquet file ({exc})") from None
        log = ReplayLog(rows, path=str(path))
    else:
        with path.open("rb") as fh:
            journal = is_journal(fh.read(16))
        if journal and cmap is not None and textlog.journal_content(path, cmap) != "raw":
            log = _load_text_journal(path, cmap)
        else:
            log = _load_journal(path) if journal else _load_other(path, cmap)
    return log


def _load_text_journal(path: Path, cmap: ColumnMap) -> ReplayLog:
    try:
        got = textlog.read_text_journal(path, cmap)
    except CsvMapError as exc:
        raise InputError(str(exc)) from None
    stats: dict[str, Any] = {"file": str(path), "kind": "journal", **got.stats.to_json(),
                             "journal": got.journal.to_json()}
    return ReplayLog(got.rows, got.host_s, None, stats, str(path),
                     logged=frozenset(cmap.targets))


def _load_other(path: Path, cmap: ColumnMap | None) -> ReplayLog:
    result = decode_file(path, column_map=cmap)
    header = result.headers[-1].info if result.headers else None
    logged = frozenset(cmap.targets) if cmap is not None and result.kind == "csv" else None
    return ReplayLog(result.rows, None, header, result.to_json(), str(path), logged=logged)


def _load_journal(path: Path) -> ReplayLog:
    dec = StreamDecoder()
    summary = JournalSummary()
    chunks: list[np.ndarray] = []
    times: list[np.ndarray] = []
    with path.open("rb") as fh:
        try:
            for rec in read_journal(fh, summary):
                if rec.kind == EVENT:
                    dec.break_stream()
                    continue
                dec.feed(rec.payload)
                rows = dec.take_rows()
                if len(rows):
                    chunks.append(rows)
                    times.append(np.full(len(rows), rec.host_ns * 1e-9))
        except ValueError as exc:
            raise InputError(f"{path}: {exc}") from None
    dec.finish()
    rows = dec.take_rows()
    if len(rows):  # completed by the end of input: no receive time better than the last
        chunks.append(rows)
        times.append(np.full(len(rows), (summary.last_ns or 0) * 1e-9))
    table = np.concatenate(chunks) if chunks else runlog.empty(0)
    host = np.concatenate(times) if times else np.zeros(0)
    header = dec.headers[-1].info if dec.headers else None
    stats: dict[str, Any] = {"file": str(path), "kind": "journal", **dec.stats.to_json(),
                             "journal": summary.to_json()}
    return ReplayLog(table, host, header, stats, str(path))
