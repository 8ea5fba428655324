"""The recorder's append-only raw journal: every received byte chunk with its host time.

File layout (little-endian)::

    file header, 16 bytes:  magic b"TLMJRNL1" (8) | created_ns int64 (host UNIX time [ns])
    records, repeated:      kind uint8 | 3 reserved bytes (0) | length uint32 |
                            host_ns int64 (host UNIX time [ns] the chunk was received) |
                            length bytes of payload

``kind`` is :data:`DATA` (payload = the bytes exactly as read from the port) or
:data:`EVENT` (payload = one UTF-8 JSON object, e.g. ``{"event": "disconnect",
"error": "..."}``; events are ``open``, ``disconnect``, ``reconnect``, ``close``).

The file is only ever appended to. Each record goes to the OS in one unbuffered write as
soon as it is made, so a killed recorder loses nothing it had read from the port; the file
is also fsync'ed at least every ``flush_s`` seconds, which bounds what an OS crash or a
power cut can take. A record cut short is reported by :func:`read_journal` as
``truncated_bytes`` and skipped.
"""

from __future__ import annotations

import json
import os
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

MAGIC = b"TLMJRNL1"
FILE_HEADER = struct.Struct("<8sq")
RECORD = struct.Struct("<B3xIq")
DATA = 1
EVENT = 2
MAX_RECORD = 1 << 24
"""Largest payload a reader accepts [bytes]; a bigger length field means a damaged file."""


class JournalError(ValueError):
    """A file that is not a journal, or a journal damaged beyond its last record."""


def is_journal(head: bytes) -> bool:
    """Whether the first bytes of a file are a journal's magic."""
    return head[: len(MAGIC)] == MAGIC


class JournalWriter:
    """Append records to a journal: unbuffered writes, fsync at least every ``flush_s`` [s].

    Appending to an existing journal keeps its records (a restarted recorder continues
    the same file); a new file gets the file header.
    """

    def __init__(self, path: str | Path, flush_s: float = 0.5) -> None:
        self.path = Path(path)
        self.flush_s = flush_s
        exists = self.path.exists() and self.path.stat().st_size > 0
        if exists:
            with self.path.open("rb") as fh:
                if not is_journal(fh.read(len(MAGIC))):
                    raise JournalError(f"{self.path}: exists and is not a journal")
        self._fh: BinaryIO = self.path.open("ab", buffering=0)
        if not exists:
            self._fh.write(FILE_HEADER.pack(MAGIC, time.time_ns()))
        self._last_flush = time.monotonic()
        self.bytes_written = 0
        self.flush()

    def data(self, chunk: bytes, host_ns: int | None = None) -> None:
        """Append received bytes with their host receive time [ns, UNIX]."""
        self._record(DATA, chunk, host_ns)

    def event(self, event: str, host_ns: int | None = None, **info: Any) -> None:
        """Append an event record (``open``, ``disconnect``, ``reconnect``, ``close``)."""
        payload = json.dumps({"event": event, **info}, sort_keys=True).encode()
        self._record(EVENT, payload, host_ns)
        self.flush()

    def _record(self, kind: int, payload: bytes, host_ns: int | None) -> None:
        ns = time.time_ns() if host_ns is None else host_ns
        view = memoryview(RECORD.pack(kind, len(payload), ns) + payload)
        while view:  # an unbuffered write may take only part of it
            view = view[self._fh.write(view) or 0 :]
        self.bytes_written += len(payload)
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Flush if ``flush_s`` has passed since the last flush."""
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Make everything written durable on disk (fsync)."""
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._fh.closed:
            self.flush()
            self._fh.close()

    def __enter__(self) -> JournalWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class JournalRecord:
    kind: int
    host_ns: int
    payload: bytes


@dataclass
class JournalSummary:
    """What :func:`read_journal` found besides the data."""

    created_ns: int = 0
    records: int = 0
    data_bytes: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    events: list[dict[str, Any]] = field(default_factory=list)
    truncated_bytes: int = 0

    def to_json(self) -> dict[str, Any]:
        span = (self.last_ns - self.first_ns) * 1e-9 if self.first_ns and self.last_ns else 0.0
        return {
            "records": self.records,
            "data_bytes": self.data_bytes,
            "host_span_s": span,
            "disconnects": sum(e.get("event") == "disconnect" for e in self.events),
            "events": self.events,
            "truncated_bytes": self.truncated_bytes,
        }


def read_journal(fh: BinaryIO, summary: JournalSummary) -> Iterator[JournalRecord]:
    """Yield a journal's complete records in order, filling ``summary`` as it goes.

    Raises
    ------
    JournalError
        The file does not start with the journal magic.
    """
    head = fh.read(FILE_HEADER.size)
    if len(head) < FILE_HEADER.size or not is_journal(head):
        raise JournalError("not a telemetry journal (bad magic)")
    summary.created_ns = FILE_HEADER.unpack(head)[1]
    while True:
        rh = fh.read(RECORD.size)
        if not rh:
            return
        if len(rh) < RECORD.size:
            summary.truncated_bytes += len(rh)
            return
        kind, length, ns = RECORD.unpack(rh)
        if length > MAX_RECORD or kind not in (DATA, EVENT):
            rest = fh.read()
            summary.truncated_bytes += len(rh) + len(rest)
            return
        payload = fh.read(length)
        if len(payload) < length:
            summary.truncated_bytes += len(rh) + len(payload)
            return
        summary.records += 1
        if summary.first_ns is None:
            summary.first_ns = ns
        summary.last_ns = ns
        if kind == EVENT:
            try:
                ev = json.loads(payload.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError):
                ev = {"event": "unreadable"}
            ev["host_ns"] = ns
            summary.events.append(ev)
        else:
            summary.data_bytes += length
        yield JournalRecord(kind, ns, payload)
