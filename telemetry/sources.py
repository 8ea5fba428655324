"""Decode a telemetry file of any supported kind, chunk by chunk, with bounded memory.

Kinds, told apart by content:

* ``journal``: the recorder's raw journal (:mod:`telemetry.journal`), recognised by magic;
  stream offsets count the received bytes only, and a recorded disconnect breaks the stream
  so a frame cut by it is counted ``truncated`` rather than glued to the next bytes.
* ``csv``: text (no 0x00 byte in the first 4 KiB, valid UTF-8). A run-log CSV written by
  :func:`twin.runlog.write_csv` is read as is; any other CSV needs a column map
  (:mod:`telemetry.csvlog`).
* ``raw``: anything else is taken as the raw byte stream from the serial port.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from telemetry.csvlog import ColumnMap, CsvMapError, CsvStats, read_csv_log
from telemetry.decoder import DecodeStats, HeaderRecord, StreamDecoder
from telemetry.journal import EVENT, JournalSummary, is_journal, read_journal
from twin import runlog

CHUNK = 1 << 20
"""Bytes read per step [bytes]."""
SNIFF = 4096


class InputError(ValueError):
    """A file that cannot be used at all (missing, unreadable, wrong kind)."""


@dataclass
class DecodeResult:
    """Everything learned from one file. ``rows`` is empty if rows went to a callback."""

    path: str
    kind: str
    stats: DecodeStats | CsvStats
    rows: np.ndarray = field(default_factory=lambda: runlog.empty(0))
    headers: list[HeaderRecord] = field(default_factory=list)
    journal: JournalSummary | None = None

    @property
    def frames(self) -> int:
        return self.stats.frames if isinstance(self.stats, DecodeStats) else self.stats.rows

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"file": self.path, "kind": self.kind}
        out.update(self.stats.to_json())
        if isinstance(self.stats, CsvStats):
            # the contract's keys, meaningful for binary logs only
            out["bytes"] = Path(self.path).stat().st_size
            out.update(crc_errors=0, resyncs=0, seq_gaps=0, dropped_frames=0)
        if self.headers:
            out["header_messages"] = len(self.headers)
            out["firmware"] = self.headers[-1].info.to_json()
        if self.journal is not None:
            out["journal"] = self.journal.to_json()
        return out


def sniff(path: Path) -> str:
    """``"journal"``, ``"csv"`` or ``"raw"`` from a file's first bytes."""
    with path.open("rb") as fh:
        head = fh.read(SNIFF)
    if is_journal(head):
        return "journal"
    if head and b"\x00" not in head:
        try:
            head.decode("utf-8")
        except UnicodeDecodeError as exc:
            if exc.start < len(head) - 4:  # not just a character cut by the sniff window
                return "raw"
        return "csv"
    return "raw"


def decode_file(
    path: str | Path,
    *,
    column_map: ColumnMap | None = None,
    on_rows: Callable[[np.ndarray], None] | None = None,
    keep_rows: bool = True,
) -> DecodeResult:
    """Decode one file into run-log rows and statistics.

    Parameters
    ----------
    column_map
        Needed for a CSV that is not a run-log CSV.
    on_rows
        Called with each chunk of decoded rows as soon as it is ready (streaming output);
        then ``result.rows`` stays empty.
    keep_rows
        False decodes for the statistics only (``telemetry info``).

    Raises
    ------
    InputError
        Missing or unreadable file, or a CSV without a usable column map.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        kind = sniff(path)
        if kind == "csv":
            return _decode_csv(path, column_map, on_rows, keep_rows)
        return _decode_binary(path, kind, on_rows, keep_rows)
    except CsvMapError as exc:
        raise InputError(str(exc)) from None
    except OSError as exc:
        raise InputError(f"{path}: {exc.strerror or exc}") from None


def _decode_binary(
    path: Path, kind: str, on_rows: Callable[[np.ndarray], None] | None, keep_rows: bool
) -> DecodeResult:
    dec = StreamDecoder(keep_rows=keep_rows or on_rows is not None)
    kept: list[np.ndarray] = []

    def drain() -> None:
        rows = dec.take_rows()
        if len(rows):
            if on_rows is not None:
                on_rows(rows)
            elif keep_rows:
                kept.append(rows)

    journal = None
    with path.open("rb") as fh:
        if kind == "journal":
            journal = JournalSummary()
            try:
                for rec in read_journal(fh, journal):
                    if rec.kind == EVENT:
                        dec.break_stream()
                    else:
                        dec.feed(rec.payload)
                        drain()
            except ValueError as exc:
                raise InputError(f"{path}: {exc}") from None
        else:
            while chunk := fh.read(CHUNK):
                dec.feed(chunk)
                drain()
    dec.finish()
    drain()
    rows = np.concatenate(kept) if kept else runlog.empty(0)
    return DecodeResult(str(path), kind, dec.stats, rows, dec.headers, journal)


def _decode_csv(
    path: Path,
    column_map: ColumnMap | None,
    on_rows: Callable[[np.ndarray], None] | None,
    keep_rows: bool,
) -> DecodeResult:
    with path.open(encoding="utf-8", errors="replace", newline="") as fh:
        first = fh.readline().strip()
    if column_map is None:
        if first.split(",") == list(runlog.COLUMN_NAMES):
            try:
                rows = runlog.read_csv(path)
            except ValueError as exc:
                raise InputError(str(exc)) from None
            stats = CsvStats(lines=len(rows) + 1, rows=len(rows))
            stats.measure(rows)
        else:
            raise InputError(
                f"{path}: a text log needs a column map (--columns MAP.toml); "
                "see docs/telemetry-format.md"
            )
    else:
        with path.open(encoding="utf-8", errors="replace", newline="") as fh:
            rows, stats = read_csv_log(fh, column_map, str(path))
    if on_rows is not None:
        on_rows(rows)
        rows = runlog.empty(0)
    elif not keep_rows:
        rows = runlog.empty(0)
    return DecodeResult(str(path), "csv", stats, rows)
