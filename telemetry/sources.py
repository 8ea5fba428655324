"""Decode a telemetry file of any supported kind, chunk by chunk, with bounded memory.

Kinds, told apart by content (:func:`sniff`):

* ``journal``: the recorder's raw journal (:mod:`telemetry.journal`), recognised by magic;
  stream offsets count the received bytes only, and a recorded disconnect breaks the stream
  so a frame cut by it is counted ``truncated`` rather than glued to the next bytes. A
  journal of text lines (a firmware printing CSV) is decoded with a column map
  (:mod:`telemetry.textlog`): its data holds a header line matching the map before any
  0x00 byte.
* ``csv``: text whose header line comes before any 0x00 byte: the run-log CSV header of
  :func:`twin.runlog.write_csv` (read as is) or, with a column map, a line holding every
  mapped column (lines before it are a boot banner, skipped). Text with neither, to its
  end, is also ``csv``: it needs a column map, or one that matches.
* ``raw``: anything else is taken as the raw byte stream from the serial port, frames after
  any amount of leading text (a boot banner).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from telemetry import textlog
from telemetry.csvlog import ColumnMap, CsvMapError, CsvRows, CsvStats
from telemetry.decoder import DecodeStats, HeaderRecords, StreamDecoder
from telemetry.journal import (
    EVENT,
    MAGIC,
    JournalError,
    JournalSummary,
    is_journal,
    read_journal,
)
from twin import runlog

CHUNK = 1 << 20
"""Bytes read per step [bytes]."""
SNIFF = 1 << 16
"""Bytes read per step while telling the kind of a file [bytes]."""
CSV_BATCH = 1 << 16
"""Rows converted per batch when reading a text log [rows]."""


class InputError(ValueError):
    """A file that cannot be used at all (missing, unreadable, wrong kind)."""


@dataclass
class DecodeResult:
    """Everything learned from one file. ``rows`` is empty if rows went to a callback."""

    path: str
    kind: str
    stats: DecodeStats | CsvStats
    rows: np.ndarray = field(default_factory=lambda: runlog.empty(0))
    headers: HeaderRecords = field(default_factory=HeaderRecords)
    journal: JournalSummary | None = None

    @property
    def frames(self) -> int:
        return self.stats.frames if isinstance(self.stats, DecodeStats) else self.stats.rows

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"file": self.path, "kind": self.kind}
        out.update(self.stats.to_json())
        if isinstance(self.stats, CsvStats):
            # the contract's keys, meaningful for binary logs only; bytes as for frames:
            # the received bytes of a journal, the file's size otherwise
            out["bytes"] = (self.journal.data_bytes if self.journal is not None
                            else Path(self.path).stat().st_size)
            out.update(crc_errors=0, resyncs=0, seq_gaps=0, dropped_frames=0)
        if self.headers:
            out["header_messages"] = len(self.headers)
            out["firmware"] = self.headers[-1].info.to_json()
        if self.journal is not None:
            out["journal"] = self.journal.to_json()
        return out


def sniff(path: Path, column_map: ColumnMap | None = None) -> str:
    """``"journal"``, ``"csv"`` or ``"raw"`` from a file's content (module docstring).

    Reads only as far as needed: the magic, a header line, or the first 0x00 byte.
    """
    with path.open("rb") as fh:
        if is_journal(fh.read(len(MAGIC))):
            return "journal"
        fh.seek(0)
        kind = textlog.content_kind(iter(lambda: fh.read(SNIFF), b""), column_map)
    return "raw" if kind == "raw" else "csv"


def existing_log(path: str | Path) -> Path:
    """``path`` as a Path, if it names a file with something in it.

    Raises
    ------
    InputError
        No such file, or an empty one.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        empty = path.stat().st_size == 0
    except OSError as exc:
        raise InputError(f"{path}: {exc.strerror or exc}") from None
    if empty:
        raise InputError(f"{path}: empty file: nothing was recorded into it")
    return path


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
        Needed for a CSV that is not a run-log CSV, and for a journal of text lines.
    on_rows
        Called with each chunk of decoded rows as soon as it is ready (streaming output);
        then ``result.rows`` stays empty.
    keep_rows
        False decodes for the statistics only (``telemetry info``).

    Raises
    ------
    InputError
        Missing, empty or unreadable file, not a journal although it has a journal's magic, or a
        text log (file or journal) without a usable column map.
    """
    path = existing_log(path)
    try:
        kind = sniff(path, column_map)
        if kind == "csv":
            return _decode_csv(path, column_map, on_rows, keep_rows)
        if kind == "journal":
            result = _decode_journal(path, column_map, on_rows, keep_rows)
        else:
            result = _decode_binary(path, kind, on_rows, keep_rows)
        if column_map is None and result.frames == 0 and _starts_with_text(path, kind):
            raise InputError(
                f"{path}: text lines and no frame: a text log needs a column map "
                "(--columns MAP.toml); see docs/telemetry-format.md"
            )
        return result
    except (CsvMapError, JournalError) as exc:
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


def _decode_journal(
    path: Path,
    column_map: ColumnMap | None,
    on_rows: Callable[[np.ndarray], None] | None,
    keep_rows: bool,
) -> DecodeResult:
    if column_map is not None and textlog.journal_content(path, column_map) != "raw":
        return _decode_text_journal(path, column_map, on_rows, keep_rows)
    return _decode_binary(path, "journal", on_rows, keep_rows)


def _starts_with_text(path: Path, kind: str) -> bool:
    with path.open("rb") as fh:
        if kind == "journal":
            return textlog.starts_with_text(textlog.journal_data(fh))
        return textlog.starts_with_text(iter(lambda: fh.read(SNIFF), b""))


def _decode_text_journal(
    path: Path,
    column_map: ColumnMap,
    on_rows: Callable[[np.ndarray], None] | None,
    keep_rows: bool,
) -> DecodeResult:
    got = textlog.read_text_journal(path, column_map, on_rows, keep_rows)
    return DecodeResult(str(path), "journal", got.stats, got.rows, journal=got.journal)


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
            # read in batches: memory stays flat in the file's length (telemetry info)
            stats = CsvStats(lines=1)
            kept_tables: list[np.ndarray] = []
            try:
                for table in runlog.iter_csv(path):
                    stats.add_times(table["t_us"], stats.rows)
                    stats.rows += len(table)
                    stats.lines += len(table)
                    if on_rows is not None:
                        on_rows(table)
                    elif keep_rows:
                        kept_tables.append(table)
            except ValueError as exc:
                raise InputError(str(exc)) from None
            rows = np.concatenate(kept_tables) if kept_tables else runlog.empty(0)
        else:
            raise InputError(
                f"{path}: a text log needs a column map (--columns MAP.toml); "
                "see docs/telemetry-format.md"
            )
        return DecodeResult(str(path), "csv", stats, rows)
    reader = CsvRows(column_map, str(path))
    kept: list[np.ndarray] = []

    def take() -> None:
        rows = reader.take_rows()
        if on_rows is not None:
            if len(rows):
                on_rows(rows)
        elif keep_rows:
            kept.append(rows)

    with path.open(encoding="utf-8", errors="replace", newline="") as fh:
        for k, line in enumerate(fh, 1):
            reader.add(line)
            if k % CSV_BATCH == 0:
                take()
    reader.finish()
    take()
    rows = np.concatenate(kept) if kept else runlog.empty(0)
    return DecodeResult(str(path), "csv", reader.stats, rows)
