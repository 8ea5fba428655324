"""Text streams (a firmware printing CSV lines) as bytes: lines, rows and host receive times.

A firmware that prints one CSV line per control step sends text, not frames. Recorded by
``telemetry record`` it becomes a journal of text chunks that split lines anywhere. This
module turns such bytes back into lines and, through a column map
(:mod:`telemetry.csvlog`, already parsed), into run-log rows:

* :class:`TextLineDecoder` splits a byte stream into lines and converts them with
  :class:`telemetry.csvlog.CsvRows` (boot banner skipped), keeping for each row the host
  time of the journal record that completed its line (the clock-drift estimate needs it).
  A line cut by a disconnect or by the end of the recording is a bad line, not a row.
* :func:`read_text_journal` does that for a whole journal.
* :func:`content_kind` (of bytes) and :func:`journal_content` (of a journal's data) tell
  text with a header line from a binary frame stream by content.
* :class:`LineCounter` counts lines and bad lines without a column map (the recorder's
  live status).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Literal

import numpy as np

from telemetry.csvlog import ColumnMap, CsvRows, CsvStats, is_header
from telemetry.journal import EVENT, JournalSummary, read_journal
from twin import runlog

MAX_LINE = 1 << 16
"""Longest line kept [bytes]; a longer run without a newline is one bad line."""
TAKE_EVERY = 1 << 14
"""Rows converted per batch while reading a whole journal."""

Kind = Literal["csv", "raw", "text"]
_CONTROL = re.compile(rb"[\x00-\x08\x0a-\x1f\x7f]")
_NOT_TEXT = re.compile(rb"[\x01-\x08\x0b\x0c\x0e-\x1f\x7f]")


def content_kind(chunks: Iterable[bytes], cmap: ColumnMap | None) -> Kind:
    """What a byte stream holds, read only as far as needed to tell.

    ``"csv"``: a header line comes before any 0x00 byte (with ``cmap``, a line holding
    every mapped column; without, the run-log CSV header of :mod:`twin.runlog`).
    ``"raw"``: a 0x00 byte (the frame delimiter, never in text) comes first; frames may
    follow any amount of leading text. ``"text"``: neither, to the end (text that needs a
    column map, or whose header the map does not match). Bytes without a 0x00 that hold
    other control characters than tab, CR and LF are not text: ``"raw"``.
    """
    runlog_header = ",".join(runlog.COLUMN_NAMES)
    partial = b""
    binary = False
    for chunk in chunks:
        binary = binary or _NOT_TEXT.search(chunk) is not None
        nul = chunk.find(b"\x00")
        text = partial + (chunk if nul < 0 else chunk[:nul])
        *complete, partial = text.split(b"\n")
        for raw_line in complete:
            line = raw_line.decode("utf-8", errors="replace").strip()
            if line == runlog_header if cmap is None else is_header(line, cmap):
                return "csv"
        if nul >= 0:
            return "raw"
        partial = partial[-MAX_LINE:]
    line = partial.decode("utf-8", errors="replace").strip()
    if line and (line == runlog_header if cmap is None else is_header(line, cmap)):
        return "csv"
    return "raw" if binary else "text"


def journal_data(fh: BinaryIO) -> Iterable[bytes]:
    """The data payloads of an open journal, in order."""
    for rec in read_journal(fh, JournalSummary()):
        if rec.kind != EVENT:
            yield rec.payload


def journal_content(path: str | Path, cmap: ColumnMap | None) -> Kind:
    """:func:`content_kind` of a journal's data payloads."""
    with Path(path).open("rb") as fh:
        return content_kind(journal_data(fh), cmap)


def starts_with_text(chunks: Iterable[bytes]) -> bool:
    """Whether a byte stream begins with a line of text: a non-blank line, valid UTF-8,
    with no 0x00 or other control character, ended by a newline (a text log, possibly
    with a zero-filled tail, rather than a frame stream).

    Random bytes pass this about once in 370 streams (a run of printable ASCII bytes,
    then a newline; measured on 200 000 seeded 512-byte streams); requiring the line to
    be non-blank and valid UTF-8 is what keeps it that rare (any line without control
    characters, blank or not UTF-8, would pass one stream in 31).
    """
    head = b""
    for chunk in chunks:
        newline = chunk.find(b"\n")
        head += chunk if newline < 0 else chunk[:newline]
        if _NOT_TEXT.search(head) is not None or b"\x00" in head:
            return False
        if newline >= 0:
            return _is_text_line(head)
        if len(head) > MAX_LINE:
            return False
    return False


def _is_text_line(raw: bytes) -> bool:
    try:
        return raw.decode("utf-8").strip() != ""
    except UnicodeDecodeError:
        return False


class TextLineDecoder:
    """Bytes of a text stream to run-log rows through a column map.

    Feed chunks with their host receive time (:meth:`feed`), mark disconnects with
    :meth:`break_stream`, call :meth:`finish` at the end, and take rows with their host
    times with :meth:`take_rows`.
    """

    def __init__(self, cmap: ColumnMap, where: str = "text stream") -> None:
        self.reader = CsvRows(cmap, where)
        self._partial = b""
        self._host_ns: list[int] = []

    @property
    def stats(self) -> CsvStats:
        return self.reader.stats

    def feed(self, data: bytes, host_ns: int) -> None:
        """Received bytes; ``host_ns`` [ns, UNIX] is when they arrived."""
        *complete, self._partial = (self._partial + data).split(b"\n")
        for raw_line in complete:
            if self.reader.add(raw_line.decode("utf-8", errors="replace")):
                self._host_ns.append(host_ns)
        if len(self._partial) > MAX_LINE:
            self.reader.cut_line()
            self._partial = b""

    def break_stream(self) -> None:
        """The stream broke (disconnect, new session): a partial line is a cut line."""
        if self._partial.strip():
            self.reader.cut_line()
        self._partial = b""

    def finish(self) -> None:
        """End of input (a last line without its newline was cut by the recording's end).

        Raises
        ------
        telemetry.csvlog.CsvMapError
            No line held every mapped column.
        """
        self.break_stream()
        self.reader.finish()

    def take_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows converted since the last call and their host receive times [ns, UNIX]."""
        host, self._host_ns = np.array(self._host_ns, dtype=np.int64), []
        return self.reader.take_rows(), host


@dataclass
class TextJournal:
    """A journal of text lines, decoded."""

    rows: np.ndarray
    host_s: np.ndarray
    """Host receive time of each row [s, UNIX]: the record that completed its line."""
    stats: CsvStats
    journal: JournalSummary


def read_text_journal(
    path: str | Path,
    cmap: ColumnMap,
    on_rows: Callable[[np.ndarray], None] | None = None,
    keep_rows: bool = True,
) -> TextJournal:
    """Decode a recorder journal of text lines with a column map.

    ``on_rows`` gets the rows batch by batch (then the result holds none); ``keep_rows``
    False decodes for the statistics only.

    Raises
    ------
    telemetry.journal.JournalError
        Not a journal.
    telemetry.csvlog.CsvMapError
        No line held every mapped column, or the header does not fit the map.
    """
    dec = TextLineDecoder(cmap, str(path))
    summary = JournalSummary()
    rows_kept: list[np.ndarray] = []
    host_kept: list[np.ndarray] = []
    pending = 0

    def take() -> None:
        rows, host = dec.take_rows()
        if on_rows is not None:
            if len(rows):
                on_rows(rows)
        elif keep_rows:
            rows_kept.append(rows)
            host_kept.append(host)

    with Path(path).open("rb") as fh:
        for rec in read_journal(fh, summary):
            if rec.kind == EVENT:
                dec.break_stream()
                continue
            dec.feed(rec.payload, rec.host_ns)
            pending += 1
            if pending >= TAKE_EVERY:
                take()
                pending = 0
    dec.finish()
    take()
    rows = np.concatenate(rows_kept) if rows_kept else runlog.empty(0)
    host = np.concatenate(host_kept) if host_kept else np.zeros(0, dtype=np.int64)
    return TextJournal(rows, host * 1e-9, dec.stats, summary)


class LineCounter:
    """Lines and bad lines of a text stream, without a column map (live status).

    A firmware prints lines of one shape (number of delimiters and of ``=`` signs, the
    latter for ``key=value`` lines): the most common shape so far is the data's, lines
    before its first one are the banner, and later lines of another shape, or holding a
    control character, are bad. ``nul_bytes``
    counts 0x00 bytes, which text never holds (a binary frame stream does).
    """

    def __init__(self, delimiter: str = ",") -> None:
        self.delimiter = delimiter.encode()
        self.lines = 0
        self.nul_bytes = 0
        self._partial = b""
        self._shapes: Counter[tuple[int, int]] = Counter()
        self._first_line: dict[tuple[int, int], int] = {}
        self._unreadable = 0

    def feed(self, data: bytes) -> None:
        self.nul_bytes += data.count(b"\x00")
        if self.nul_bytes:  # a frame stream: not text, no line counting to pay for
            return
        *complete, self._partial = (self._partial + data).split(b"\n")
        for line in complete:
            self._line(line)
        if len(self._partial) > MAX_LINE:
            self._unreadable += 1
            self.lines += 1
            self._partial = b""

    def _line(self, line: bytes) -> None:
        line = line.rstrip(b"\r")
        self.lines += 1
        if _CONTROL.search(line):
            self._unreadable += 1
            return
        shape = (line.count(self.delimiter), line.count(b"="))
        self._shapes[shape] += 1
        self._first_line.setdefault(shape, self.lines)

    @property
    def bad_lines(self) -> int:
        """Lines after the first line of the data's shape that are not of that shape."""
        if not self._shapes:
            return self._unreadable
        shape, count = self._shapes.most_common(1)[0]
        return self.lines - (self._first_line[shape] - 1) - count

    @property
    def banner_lines(self) -> int:
        """Lines before the first line of the data's shape."""
        if not self._shapes:
            return 0
        shape, _ = self._shapes.most_common(1)[0]
        return self._first_line[shape] - 1

    @property
    def looks_like_text(self) -> bool:
        return self.lines > 0 and self.nul_bytes == 0
