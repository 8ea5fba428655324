"""Streaming frame decoder: bytes in, run-log rows (``twin.runlog.DTYPE``) out.

Feed it byte chunks of any size as they arrive (:meth:`StreamDecoder.feed`), call
:meth:`StreamDecoder.finish` at the end of the input, and take decoded rows with
:meth:`StreamDecoder.take_rows` whenever convenient. Memory is bounded by the chunk size
plus the rows not yet taken: a run of bytes longer than :data:`MAX_FRAME` without a
delimiter is dropped (reason ``length``) instead of buffered.

Nothing here raises on bad bytes. Every rejected frame is counted under one reason, with
the stream byte offsets of the first few (:class:`DecodeStats`):

=================  =======================================================================
reason             meaning
=================  =======================================================================
``cobs_error``     the bytes between two delimiters are not valid COBS
``crc_fail``       CRC-32 mismatch
``length``         body too short, wrong size for its layout, or no delimiter in
                   ``MAX_FRAME`` bytes
``unknown_type``   CRC good but the message type is not one this decoder knows
``unknown_schema`` CRC good, known type, but a schema version not in ``wire.LAYOUTS``
``truncated``      the input ended inside a frame (the last, incomplete frame)
=================  =======================================================================

Accepted frames are checked for continuity and the anomalies counted as events (the frame
itself is kept: it passed its CRC, so it is what the firmware sent):

=================  =======================================================================
``seq_gap``        seq jumped forward by more than 1; ``dropped_frames`` adds the missing
``seq_reset``      seq repeated or went backwards (firmware restart)
``time_backwards`` t_us went backwards (by less than half the 32-bit range)
=================  =======================================================================

The 32-bit seq and t_us are unwrapped into int64: a forward step modulo 2**32 smaller than
2**31 is a step forward (across a wrap if need be), anything else is a step backwards.

Firmware in the loop (``twin hil`` journals, docs/hil.md): the stream then holds the
twin's header and sensor frames and the firmware's frames, told apart by message type:
its commands, and the headers it may send with its own configuration (told from the
twin's header by the absence of :data:`telemetry.wire.HIL_PROTOCOL_KEY`). The firmware's
frames keep their own counter, so they take no part in the continuity checks above. Its
headers are kept with the others (the last header, e.g. its level calibration, is the
one a replay uses). Each command fills the duties (and the estimate, where it reports
one) of the sample row it answers (``answers`` = that row's seq), so a decoded run looks
like a field log; a row answered with the *calibrating* status (the boot phase) is left
out and counted in ``boot_frames``. Once a header with the protocol key has been seen,
:meth:`StreamDecoder.take_rows` holds the newest row back until the next sample or the end
of the input, so its command can still reach it; a command whose row was already taken or
never seen is counted in ``commands_unmatched``.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from telemetry import wire
from telemetry.framing import CRC_RESIDUE, CobsError, cobs_decode
from twin import runlog

MAX_FRAME = 1024
"""Longest encoded frame accepted [bytes]; longer runs without a delimiter are dropped."""
FIRST_OFFSETS = 8
"""How many byte offsets are kept per reason."""

REJECT_REASONS: tuple[str, ...] = (
    "cobs_error", "crc_fail", "length", "unknown_type", "unknown_schema", "truncated",
)
EVENT_KINDS: tuple[str, ...] = ("seq_gap", "seq_reset", "time_backwards")

_HALF = 1 << 31
_MIN_BODY = wire.COMMON.size + 4
_COMMON_DTYPE = np.dtype(wire.COMMON_FIELDS)
_LAYOUTS = {bytes([t, v]): lay for (t, v), lay in wire.LAYOUTS.items()}
_SAMPLE_KEYS = {bytes([wire.MSG_SAMPLE, v]): v for v in wire.SAMPLE_DTYPES}


@dataclass
class Tally:
    """A count and the stream byte offsets of its first few occurrences."""

    count: int = 0
    first_offsets: list[int] = field(default_factory=list)

    def add(self, offset: int, n: int = 1) -> None:
        self.count += n
        if len(self.first_offsets) < FIRST_OFFSETS:
            self.first_offsets.append(int(offset))


@dataclass
class HeaderRecord:
    """A decoded header message and where it was."""

    offset: int
    seq: int
    t_us: int
    info: wire.HeaderInfo


class HeaderRecords:
    """The header messages a decoder saw, in bounded memory: the first
    :data:`FIRST_HEADERS`, the last, and how many there were.

    ``len()`` is the count; iteration gives the kept records in stream order; index 0 ..
    ``FIRST_HEADERS - 1`` and -1 (the last, which replay uses) are available.
    """

    def __init__(self) -> None:
        self.first: list[HeaderRecord] = []
        self.last: HeaderRecord | None = None
        self.count = 0

    def append(self, record: HeaderRecord) -> None:
        """Count one header message, keeping it if it is among the first or is the last."""
        self.count += 1
        if len(self.first) < FIRST_HEADERS:
            self.first.append(record)
        self.last = record

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[HeaderRecord]:
        yield from self.first
        if self.count > len(self.first) and self.last is not None:
            yield self.last

    def __getitem__(self, index: int) -> HeaderRecord:
        if index == -1 and self.last is not None:
            return self.last
        if 0 <= index < len(self.first):
            return self.first[index]
        raise IndexError(f"header {index}: only the first {FIRST_HEADERS} and the last of "
                         f"{self.count} are kept")


FIRST_HEADERS = 8
"""Header messages a decoder keeps from the start of a stream (then only the last)."""


@dataclass
class DecodeStats:
    """What a decoder saw. Offsets are byte offsets in the decoded byte stream.

    ``duration_s`` sums the forward steps of t_us between accepted frames, so a firmware
    restart does not make it negative; ``rate_hz`` is accepted frames per that duration.
    """

    bytes: int = 0
    frames: int = 0
    frames_by_type: dict[str, int] = field(default_factory=dict)
    rejects: dict[str, Tally] = field(default_factory=lambda: {r: Tally() for r in REJECT_REASONS})
    events: dict[str, Tally] = field(default_factory=lambda: {e: Tally() for e in EVENT_KINDS})
    resyncs: int = 0
    bytes_skipped: int = 0
    dropped_frames: int = 0
    duration_us: int = 0
    first_t_us: int | None = None
    last_t_us: int | None = None
    first_seq: int | None = None
    """seq of the first accepted frame: above 0, frames were sent before the log began."""
    boot_frames: int = 0
    """Sample rows answered by a command with the calibrating status: the firmware's boot
    phase (level jig, hold), left out of the rows like a field log leaves them out."""
    commands_unmatched: int = 0
    """Command frames (firmware in the loop) whose sample row was not found. Command
    frames are counted in ``frames_by_type["command"]``, not in ``frames`` (the sample
    stream's frames, whose rate ``rate_hz`` is)."""

    @property
    def duration_s(self) -> float:
        return self.duration_us * 1e-6

    @property
    def rate_hz(self) -> float:
        return (self.frames - 1) / self.duration_s if self.duration_us > 0 else 0.0

    @property
    def rejected(self) -> int:
        return sum(t.count for t in self.rejects.values())

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict with the contract's flat keys first."""
        out: dict[str, Any] = {
            "frames": self.frames,
            "bytes": self.bytes,
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "crc_errors": self.rejects["crc_fail"].count,
            "resyncs": self.resyncs,
            "seq_gaps": self.events["seq_gap"].count,
            "dropped_frames": self.dropped_frames,
            "first_seq": self.first_seq,
            "time_backwards": self.events["time_backwards"].count,
            "rejected_frames": self.rejected,
            "bytes_skipped": self.bytes_skipped,
            "frames_by_type": dict(self.frames_by_type),
            "commands_unmatched": self.commands_unmatched,
            "boot_frames": self.boot_frames,
            "rejects": {k: asdict(v) for k, v in self.rejects.items()},
            "events": {k: asdict(v) for k, v in self.events.items()},
        }
        return out


def sample_rows(recs: np.ndarray, seq: np.ndarray, t_us: np.ndarray) -> np.ndarray:
    """Sample records of any released version as run-log rows.

    ``seq`` and ``t_us`` are the unwrapped int64 values. Columns the wire does not carry
    (true_*, torque_*) stay NaN, as :func:`twin.runlog.empty` leaves them.
    """
    rows = runlog.empty(len(recs))
    rows["t_us"] = t_us
    rows["seq"] = seq
    # schema version 1 (the only released one); a later version adds its own mapping here
    for i, a in enumerate(runlog.IMU_AXES):
        rows[f"imu_{a}"] = recs["imu"][:, i]
    rows["enc_rw"] = recs["enc"][:, 0]
    rows["enc_wheel"] = recs["enc"][:, 1]
    for i, name in enumerate(runlog.INPUT_NAMES):
        rows[name] = recs["duty"][:, i]
    for i, s in enumerate(runlog.STATE_NAMES):
        rows[f"est_{s}"] = recs["est"][:, i]
    rows["battery_v"] = recs["battery_v"]
    rows["loop_overruns"] = recs["loop_overruns"]
    rows["tx_drops"] = recs["tx_drops"]
    return rows


class StreamDecoder:
    """Incremental decoder of the COBS/CRC-32 frame stream.

    Parameters
    ----------
    keep_rows
        Keep decoded sample rows for :meth:`take_rows`. A live monitor that only wants
        counts passes False and memory stays constant.
    """

    def __init__(self, keep_rows: bool = True) -> None:
        self.stats = DecodeStats()
        self.headers = HeaderRecords()
        self.keep_rows = keep_rows
        self._rows: list[np.ndarray] = []
        self._keep: list[np.ndarray] = []  # per row of self._rows: not a boot-phase row
        self._tail = b""
        self._tail_pos = 0  # stream offset of self._tail[0]
        self._discarding = False
        self._in_bad = False
        self._prev_seq: int | None = None  # last accepted raw seq, and unwrapped
        self._seq_u = 0
        self._prev_t: int | None = None
        self._t_u = 0
        self._hold_last = False  # a firmware-in-the-loop stream (module docstring)
        self._finished = False

    # -- input -------------------------------------------------------------------------
    def feed(self, data: bytes) -> None:
        """Decode what ``data`` completes; keep an incomplete last frame for later."""
        if not data:
            return
        data = bytes(data)
        self.stats.bytes += len(data)
        pos = self._tail_pos + len(self._tail)
        if self._discarding:
            z = data.find(0)
            if z < 0:
                self.stats.bytes_skipped += len(data)
                self._tail_pos = pos + len(data)
                return
            self.stats.bytes_skipped += z + 1
            data = data[z + 1 :]
            pos += z + 1
            self._discarding = False
            self._tail, self._tail_pos = b"", pos
        buf = self._tail + data if self._tail else data
        pieces = buf.split(b"\x00")
        tail = pieces.pop()
        self._process(pieces, self._tail_pos)
        self._tail_pos = self._tail_pos + len(buf) - len(tail)
        self._tail = tail
        if len(tail) > MAX_FRAME:
            self._reject("length", self._tail_pos, len(tail))
            self._tail_pos += len(tail)
            self._tail = b""
            self._discarding = True

    def break_stream(self) -> None:
        """The byte stream was interrupted (a disconnect): an unfinished frame is lost."""
        if self._tail:
            self._reject("truncated", self._tail_pos, len(self._tail))
        self._tail_pos += len(self._tail)
        self._tail = b""
        self._discarding = False
        self._in_bad = False

    def finish(self) -> None:
        """End of input: a last frame that lacks only its delimiter is still accepted."""
        if self._tail and not self._discarding:
            tail, pos = self._tail, self._tail_pos
            self._tail = b""
            self._tail_pos += len(tail)
            self._process([tail], pos, last=True)
        self.break_stream()
        self._finished = True

    def take_rows(self) -> np.ndarray:
        """The sample rows decoded since the last call, in stream order."""
        if not self._rows:
            return runlog.empty(0)
        rows = self._rows[0] if len(self._rows) == 1 else np.concatenate(self._rows)
        keep = self._keep[0] if len(self._keep) == 1 else np.concatenate(self._keep)
        self._rows, self._keep = [], []
        if self._hold_last and not self._finished and len(rows):
            self._rows, self._keep = [rows[-1:].copy()], [keep[-1:].copy()]
            rows, keep = rows[:-1], keep[:-1]
        return rows if keep.all() else rows[keep]

    # -- internals ---------------------------------------------------------------------
    def _reject(self, reason: str, offset: int, nbytes: int) -> None:
        self.stats.rejects[reason].add(offset)
        self.stats.bytes_skipped += nbytes
        if not self._in_bad:
            self.stats.resyncs += 1
            self._in_bad = True

    def _process(self, pieces: list[bytes], pos: int, last: bool = False) -> None:
        """Check each delimited piece; collect accepted bodies, then decode them at once."""
        heads: list[bytes] = []
        offsets: list[int] = []
        samples: dict[int, tuple[list[bytes], list[int]]] = {}
        header_idx: list[tuple[int, bytes]] = []
        side: list[tuple[int, bytes]] = []  # firmware in the loop: its commands and headers
        layouts = _LAYOUTS
        sample_keys = _SAMPLE_KEYS
        crc = zlib.crc32
        decode = cobs_decode
        for piece in pieces:
            n = len(piece)
            if n == 0:  # back-to-back delimiters: idle filler, not an error
                pos += 1
                continue
            reason = None
            try:
                body = decode(piece)
            except CobsError:
                reason = "cobs_error"
            else:
                m = len(body)
                if m < _MIN_BODY:
                    reason = "length"
                elif crc(body) != CRC_RESIDUE:
                    reason = "crc_fail"
                else:
                    key = body[:2]
                    lay = layouts.get(key)
                    if lay is None:
                        known = body[0] in wire.MSG_NAMES
                        reason = "unknown_schema" if known else "unknown_type"
                    elif m != lay.size and (
                        not lay.variable or not wire.body_size_ok(lay.msg_type, lay.version, body)
                    ):
                        reason = "length"
            if reason is not None:
                self._reject("truncated" if last else reason, pos, n)
                pos += n + 1
                continue
            self._in_bad = False
            if body[0] == wire.MSG_COMMAND or (
                    body[0] == wire.MSG_HEADER and self._from_firmware(body)):
                side.append((pos, body))
                pos += n + 1
                continue
            ver = sample_keys.get(key)
            if ver is not None:
                bucket = samples.get(ver)
                if bucket is None:
                    bucket = samples[ver] = ([], [])
                bucket[0].append(body)
                bucket[1].append(len(heads))
            else:
                header_idx.append((len(heads), body))
            heads.append(body[:12])
            offsets.append(pos)
            pos += n + 1
        if heads:
            self._accept(heads, offsets, samples, header_idx)
        if side:
            self._apply_side(side)

    def _from_firmware(self, body: bytes) -> bool:
        """Whether a header is a firmware-in-the-loop firmware's own (module docstring):
        after the twin's header (which carries the protocol key), one without the key."""
        if wire.HIL_PROTOCOL_KEY in wire.parse_header(body)[2].params:
            self._hold_last = True
            return False
        return self._hold_last

    def _apply_side(self, frames: list[tuple[int, bytes]]) -> None:
        """Fill each command's duties and estimate into the row it answers; keep the
        firmware's headers (their seq and t_us as sent: they have their own counter)."""
        st = self.stats
        for pos, body in frames:
            if body[0] == wire.MSG_HEADER:
                seq, t_us, info = wire.parse_header(body)
                st.frames_by_type["header"] = st.frames_by_type.get("header", 0) + 1
                self.headers.append(HeaderRecord(pos, seq, t_us, info))
                continue
            try:
                cmd = wire.parse_command(body)
            except ValueError:
                st.commands_unmatched += 1
                continue
            st.frames_by_type["command"] = st.frames_by_type.get("command", 0) + 1
            if not self.keep_rows:  # no rows to pair with (telemetry info): count by status
                if cmd.status & wire.STATUS_CALIBRATING:
                    st.boot_frames += 1
            elif not self._fill(cmd):
                st.commands_unmatched += 1

    def _fill(self, cmd: wire.Command) -> bool:
        """Write ``cmd`` into the newest row with its ``answers`` seq (or, for a boot-phase
        command, leave that row out); False if there is no such row."""
        for rows, keep in zip(reversed(self._rows), reversed(self._keep), strict=True):
            hit = np.flatnonzero(rows["seq"] % wire.U32 == cmd.answers)
            if len(hit):
                i = hit[-1]
                if cmd.status & wire.STATUS_CALIBRATING:
                    keep[i] = False
                    self.stats.boot_frames += 1
                    return True
                for name, duty in zip(runlog.INPUT_NAMES, cmd.duties, strict=True):
                    rows[name][i] = duty
                for s, value in zip(runlog.STATE_NAMES, cmd.est, strict=True):
                    if np.isfinite(value):
                        rows[f"est_{s}"][i] = value
                return True
        return False

    def _accept(
        self,
        heads: list[bytes],
        offsets: list[int],
        samples: dict[int, tuple[list[bytes], list[int]]],
        header_idx: list[tuple[int, bytes]],
    ) -> None:
        common = np.frombuffer(b"".join(heads), dtype=_COMMON_DTYPE)
        seq_u, t_u = self._unwrap(common["seq"], common["t_us"], np.asarray(offsets))
        st = self.stats
        st.frames += len(heads)
        for ver, (bodies, idx) in samples.items():
            name = "sample" if ver == wire.SCHEMA_VERSION else f"sample_v{ver}"
            st.frames_by_type[name] = st.frames_by_type.get(name, 0) + len(bodies)
            if self.keep_rows:
                recs = np.frombuffer(b"".join(bodies), dtype=wire.SAMPLE_DTYPES[ver])
                ix = np.asarray(idx)
                self._rows.append(sample_rows(recs, seq_u[ix], t_u[ix]))
                self._keep.append(np.ones(len(recs), dtype=bool))
        for i, body in header_idx:
            _, _, info = wire.parse_header(body)
            if wire.HIL_PROTOCOL_KEY in info.params:
                self._hold_last = True
            st.frames_by_type["header"] = st.frames_by_type.get("header", 0) + 1
            self.headers.append(HeaderRecord(offsets[i], int(seq_u[i]), int(t_u[i]), info))

    def _unwrap(
        self, seq: np.ndarray, t: np.ndarray, offsets: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Unwrapped int64 seq and t_us of accepted frames; count gaps and backward steps."""
        st = self.stats
        s = seq.astype(np.int64)
        tt = t.astype(np.int64)
        if self._prev_seq is None:
            self._prev_seq, self._seq_u = int(s[0]) - 1, int(s[0]) - 1
            self._prev_t, self._t_u = int(tt[0]), int(tt[0])
            st.first_t_us = int(tt[0])
            st.first_seq = int(s[0])
        assert self._prev_t is not None
        ds = np.diff(s, prepend=self._prev_seq) % wire.U32
        dt = np.diff(tt, prepend=self._prev_t) % wire.U32
        gap = (ds > 1) & (ds < _HALF)
        reset = (ds == 0) | (ds >= _HALF)
        back = dt >= _HALF
        for kind, mask in (("seq_gap", gap), ("seq_reset", reset), ("time_backwards", back)):
            if mask.any():
                tally = st.events[kind]
                for off in offsets[mask][: FIRST_OFFSETS - len(tally.first_offsets)]:
                    tally.first_offsets.append(int(off))
                tally.count += int(mask.sum())
        st.dropped_frames += int((ds[gap] - 1).sum())
        ds_signed = np.where(ds >= _HALF, ds - wire.U32, ds)
        dt_signed = np.where(back, dt - wire.U32, dt)
        seq_u = self._seq_u + np.cumsum(ds_signed)
        t_u = self._t_u + np.cumsum(dt_signed)
        st.duration_us += int(dt[~back].sum())
        self._prev_seq, self._seq_u = int(s[-1]), int(seq_u[-1])
        self._prev_t, self._t_u = int(tt[-1]), int(t_u[-1])
        st.last_t_us = self._t_u
        return seq_u, t_u


def decode_bytes(data: bytes) -> tuple[np.ndarray, StreamDecoder]:
    """Decode a complete byte stream: ``(rows, decoder)`` (stats and headers on it)."""
    dec = StreamDecoder()
    dec.feed(data)
    dec.finish()
    return dec.take_rows(), dec
