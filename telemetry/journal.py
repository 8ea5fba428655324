"""The recorder's append-only raw journal: every received byte chunk with its host time.

File layout, version 2 (little-endian)::

    file header, 16 bytes:  magic b"TLMJRNL2" (8) | created_ns int64 (host UNIX time [ns])
    records, repeated, 28-byte record header then the payload:
        marker b"\\xffJR\\xfe" (4) | kind uint8 | 3 reserved bytes (0) | length uint32 |
        host_ns int64 (host UNIX time [ns] the chunk was received) |
        payload_crc uint32 (CRC-32 of the payload) |
        header_crc uint32 (CRC-32 of the 20 bytes from kind to payload_crc) |
        length bytes of payload

``kind`` is :data:`DATA` (payload = the bytes exactly as read from the port) or
:data:`EVENT` (payload = one UTF-8 JSON object, e.g. ``{"event": "disconnect",
"error": "..."}``; events are ``open``, ``disconnect``, ``reconnect``, ``close``).

A reader that meets a record that does not check (torn by a power cut, a corrupt length
field, flipped bits) searches forward for the next marker whose record checks and goes on
from there, so everything intact after the damage is read back. 0xFF and 0xFE never occur
in UTF-8 text, so a text stream never holds a marker; a false marker inside binary data is
rejected by the header CRC. Damage followed by good records is reported as skipped regions
(byte offsets in the file and sizes); damage running to the end of the file as
``truncated_bytes``.

Version 1 (magic ``TLMJRNL1``, records ``kind uint8 | 3 reserved | length uint32 |
host_ns int64 | payload``, 16-byte record header, no marker or checksum) still reads. Its
records are resynchronised by plausibility instead: a record header is taken as good when
its kind is known, its reserved bytes are 0, its length is at most :data:`MAX_RECORD` and
the next record header (or the end of the file) follows it. Appending to a version-1 file
writes version-1 records, so a file keeps one format.

The file is only ever appended to. Each record goes to the OS in one unbuffered write as
soon as it is made, so a killed recorder loses nothing it had read from the port; the file
is also fsync'ed at least every ``flush_s`` seconds, which bounds what an OS crash or a
power cut can take.
"""

from __future__ import annotations

import json
import os
import struct
import time
import zlib
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from telemetry.decoder import Tally

MAGIC = b"TLMJRNL2"
MAGIC_V1 = b"TLMJRNL1"
VERSIONS = {MAGIC_V1: 1, MAGIC: 2}
FILE_HEADER = struct.Struct("<8sq")
MARKER = b"\xffJR\xfe"
RECORD = struct.Struct("<4sB3xIqII")
"""Version-2 record header: marker, kind, length, host_ns, payload_crc, header_crc."""
RECORD_V1 = struct.Struct("<B3xIq")
DATA = 1
EVENT = 2
MAX_RECORD = 1 << 24
"""Largest payload a reader accepts [bytes]; a bigger length field means a damaged record."""
SCAN_BLOCK = 1 << 16
"""Bytes read per step while searching for the next good record [bytes]."""


class JournalError(ValueError):
    """A file that is not a journal."""


def is_journal(head: bytes) -> bool:
    """Whether the first bytes of a file are a journal's magic (any version)."""
    return head[: len(MAGIC)] in VERSIONS


def _record_bytes(kind: int, payload: bytes, host_ns: int, version: int) -> bytes:
    if version == 1:
        return RECORD_V1.pack(kind, len(payload), host_ns) + payload
    body = struct.pack("<B3xIqI", kind, len(payload), host_ns, zlib.crc32(payload))
    return MARKER + body + struct.pack("<I", zlib.crc32(body)) + payload


class JournalWriter:
    """Append records to a journal: unbuffered writes, fsync at least every ``flush_s`` [s].

    Appending to an existing journal keeps its records and its format version (a
    restarted recorder continues the same file); a new file gets the version-2 header.
    """

    def __init__(self, path: str | Path, flush_s: float = 0.5) -> None:
        self.path = Path(path)
        self.flush_s = flush_s
        exists = self.path.exists() and self.path.stat().st_size > 0
        self.version = 2
        if exists:
            with self.path.open("rb") as fh:
                magic = fh.read(len(MAGIC))
            if magic not in VERSIONS:
                raise JournalError(f"{self.path}: exists and is not a journal")
            self.version = VERSIONS[magic]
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
        view = memoryview(_record_bytes(kind, payload, ns, self.version))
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
    """What :func:`read_journal` found besides the data.

    ``skipped`` counts damaged regions that good records follow (offsets: where each
    starts, in bytes from the start of the file), ``skipped_bytes`` their total size;
    ``truncated_bytes`` is the damage that runs to the end of the file, starting at
    ``truncated_at``.
    """

    created_ns: int = 0
    version: int = 0
    records: int = 0
    data_bytes: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    events: list[dict[str, Any]] = field(default_factory=list)
    skipped: Tally = field(default_factory=Tally)
    skipped_bytes: int = 0
    truncated_bytes: int = 0
    truncated_at: int | None = None

    def to_json(self) -> dict[str, Any]:
        span = (self.last_ns - self.first_ns) * 1e-9 if self.first_ns and self.last_ns else 0.0
        return {
            "version": self.version,
            "records": self.records,
            "data_bytes": self.data_bytes,
            "host_span_s": span,
            "disconnects": sum(e.get("event") == "disconnect" for e in self.events),
            "events": self.events,
            "skipped": {**asdict(self.skipped), "bytes": self.skipped_bytes},
            "truncated_bytes": self.truncated_bytes,
            "truncated_at": self.truncated_at,
        }

    def note_damage(self, start: int, end: int, at_eof: bool) -> None:
        if end <= start:
            return
        if at_eof:
            self.truncated_bytes += end - start
            self.truncated_at = start
        else:
            self.skipped.add(start)
            self.skipped_bytes += end - start


def read_journal(fh: BinaryIO, summary: JournalSummary) -> Iterator[JournalRecord]:
    """Yield a journal's intact records in order, filling ``summary`` as it goes.

    ``fh`` must be seekable (an open file). Damaged stretches are skipped and reported
    in ``summary`` (module docstring); nothing here raises on damage. Where damage was
    skipped and good records follow, an :data:`EVENT` record ``{"event": "skipped",
    "offset": ..., "bytes": ...}`` is yielded (not counted in ``summary.records``), so a
    decoder breaks its stream there as at a disconnect.

    Raises
    ------
    JournalError
        The file does not start with a journal magic.
    """
    head = fh.read(FILE_HEADER.size)
    if len(head) < FILE_HEADER.size or not is_journal(head):
        raise JournalError("not a telemetry journal (bad magic)")
    magic, summary.created_ns = FILE_HEADER.unpack(head)
    summary.version = VERSIONS[magic]
    read_one, find_next = (_read_v1, _find_v1) if summary.version == 1 else (_read_v2, _find_v2)
    pos = FILE_HEADER.size
    damage_at: int | None = None
    while True:
        got = read_one(fh)  # each read leaves fh at the end of the record it returns
        if got is not None:
            rec, size = got
            if damage_at is not None:
                summary.note_damage(damage_at, pos, at_eof=False)
                yield _gap(damage_at, pos, summary.last_ns or rec.host_ns)
                damage_at = None
            _count(summary, rec)
            yield rec
            pos += size
            continue
        if damage_at is None:
            damage_at = pos
        nxt = find_next(fh, pos + 1)
        if nxt is None:
            end = fh.seek(0, os.SEEK_END)
            summary.note_damage(damage_at, end, at_eof=True)
            return
        pos = nxt
        fh.seek(pos)


def _gap(start: int, end: int, host_ns: int) -> JournalRecord:
    """The event a reader yields where it skipped damage: bytes are missing there, so a
    decoder must not glue what comes before and after (not counted as a record)."""
    payload = json.dumps({"event": "skipped", "offset": start, "bytes": end - start})
    return JournalRecord(EVENT, host_ns, payload.encode())


def _count(summary: JournalSummary, rec: JournalRecord) -> None:
    summary.records += 1
    if summary.first_ns is None:
        summary.first_ns = rec.host_ns
    summary.last_ns = rec.host_ns
    if rec.kind == EVENT:
        try:
            ev = json.loads(rec.payload.decode("utf-8"))
        except (ValueError, RecursionError):  # bad UTF-8 or JSON, or absurdly nested
            ev = {"event": "unreadable"}
        if not isinstance(ev, dict):
            ev = {"event": "unreadable"}
        ev["host_ns"] = rec.host_ns
        summary.events.append(ev)
    else:
        summary.data_bytes += len(rec.payload)


def _read_v2(fh: BinaryIO) -> tuple[JournalRecord, int] | None:
    """The record at the current position and its size, or None if it does not check.
    At the end of the file (nothing left) returns None too; the caller finds no next."""
    head = fh.read(RECORD.size)
    if len(head) < RECORD.size:
        return None
    marker, kind, length, ns, payload_crc, header_crc = RECORD.unpack(head)
    if marker != MARKER or zlib.crc32(head[4:24]) != header_crc:
        return None
    if kind not in (DATA, EVENT) or length > MAX_RECORD:
        return None
    payload = fh.read(length)
    if len(payload) < length or zlib.crc32(payload) != payload_crc:
        return None
    return JournalRecord(kind, ns, payload), RECORD.size + length


def _find_v2(fh: BinaryIO, start: int) -> int | None:
    """Offset of the next marker at or after ``start``, or None."""
    return _scan(fh, start, MARKER)


def _plausible_v1(head: bytes) -> bool:
    if len(head) < RECORD_V1.size or head[1:4] != b"\x00\x00\x00":
        return False
    kind, length, ns = RECORD_V1.unpack(head)
    return kind in (DATA, EVENT) and length <= MAX_RECORD and ns >= 0


def _read_v1(fh: BinaryIO) -> tuple[JournalRecord, int] | None:
    head = fh.read(RECORD_V1.size)
    if not _plausible_v1(head):
        return None
    kind, length, ns = RECORD_V1.unpack(head)
    payload = fh.read(length)
    if len(payload) < length:
        return None
    after = fh.read(RECORD_V1.size)
    # without a checksum, a record is believed when the next one starts where its length
    # says (or the file ends, possibly inside that next header)
    if len(after) == RECORD_V1.size and not _plausible_v1(after):
        return None
    fh.seek(-len(after), os.SEEK_CUR)
    return JournalRecord(kind, ns, payload), RECORD_V1.size + length


def _find_v1(fh: BinaryIO, start: int) -> int | None:
    """Offset of the next plausible version-1 record header at or after ``start``."""
    pos = start
    while (hit := _scan(fh, pos + 1, b"\x00\x00\x00")) is not None:
        fh.seek(hit - 1)
        if _plausible_v1(fh.read(RECORD_V1.size)):
            return hit - 1
        pos = hit
    return None


def _scan(fh: BinaryIO, start: int, needle: bytes) -> int | None:
    """Offset of the first ``needle`` at or after ``start``, reading in blocks."""
    pos = start
    keep = b""
    while True:
        fh.seek(pos)
        block = fh.read(SCAN_BLOCK)
        if not block:
            return None
        buf = keep + block
        i = buf.find(needle)
        if i >= 0:
            return pos - len(keep) + i
        keep = buf[-(len(needle) - 1):] if len(needle) > 1 else b""
        pos += len(block)
