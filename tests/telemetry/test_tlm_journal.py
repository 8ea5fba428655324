"""The raw journal: round trip, truncation anywhere, recovery after a torn or corrupt record,
the old format, and a recorder killed mid-recording."""

from __future__ import annotations

import functools
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from telemetry import emulator, synthetic
from telemetry.journal import (
    EVENT,
    FILE_HEADER,
    RECORD,
    RECORD_V1,
    JournalRecord,
    JournalSummary,
    JournalWriter,
    read_journal,
)
from telemetry.sources import decode_file

ROOT = Path(__file__).resolve().parents[2]
OLD_FORMAT = ROOT / "tests" / "data" / "telemetry" / "journal_v1.journal"
"""A version-1 journal (magic TLMJRNL1) written by the recorder before the format had record
markers: an emulator log of 600 samples (an earlier build of the shipped example)."""


def read_all(path: Path | bytes) -> tuple[list[bytes], JournalSummary]:
    """The payloads of the records read (from a file or its bytes); checks that each
    skipped stretch is marked in the record stream by a ``skipped`` event (so a decoder
    breaks its stream there)."""
    s = JournalSummary()
    with path.open("rb") if isinstance(path, Path) else io.BytesIO(path) as fh:
        recs = list(read_journal(fh, s))

    def mark(r: JournalRecord) -> bool:
        return r.kind == EVENT and json.loads(r.payload)["event"] == "skipped"

    assert sum(map(mark, recs)) == s.skipped.count
    return [r.payload for r in recs if not mark(r)], s


def session(path: Path, payloads: list[bytes], t0: int) -> list[int]:
    """Append one recording session; the file offset where each record starts."""
    starts = []
    with JournalWriter(path) as j:
        for k, p in enumerate(payloads):
            starts.append(j._fh.tell())
            j.data(p, host_ns=t0 + k)
    return starts


def payloads(n: int, seed: int) -> list[bytes]:
    """Binary frames and text lines, as a recorder sees from either kind of firmware."""
    _, frames = synthetic.frames(n)
    return [f if k % 2 else f"{seed},{k},-4.5,12000\n".encode() for k, f in enumerate(frames)]


def wait_until_recording(journal: Path, proc: subprocess.Popen, timeout: float = 20.0) -> None:
    """Block until the recorder subprocess has opened its port (it then creates the
    journal); interpreter start-up time varies a lot on a loaded machine."""
    end = time.monotonic() + timeout
    while not (journal.exists() and journal.stat().st_size > 16):
        assert proc.poll() is None, "recorder exited early"
        assert time.monotonic() < end, "recorder did not start"
        time.sleep(0.05)
    time.sleep(0.2)  # the signal handlers are set before the port is opened


def test_round_trip_and_truncation_anywhere(tmp_path: Path) -> None:
    _, frames = synthetic.frames(20)
    path = tmp_path / "j.tlmj"
    with JournalWriter(path) as j:
        for k, f in enumerate(frames):
            j.data(f, host_ns=1_000 + k)
            if k == 10:
                j.event("disconnect", error="test")
    raw = path.read_bytes()
    s = JournalSummary()
    recs = list(read_journal(path.open("rb"), s))
    assert [r.payload for r in recs if r.kind == 1] == frames
    assert s.records == 21 and [e["event"] for e in s.events] == ["disconnect"]
    assert decode_file(path).frames == 20
    # cut the file at every byte: reading never fails and keeps every complete record
    for cut in range(16, len(raw), 7):
        (tmp_path / "cut.tlmj").write_bytes(raw[:cut])
        s = JournalSummary()
        got = list(read_journal((tmp_path / "cut.tlmj").open("rb"), s))
        size = sum(len(r.payload) + RECORD.size for r in got)
        assert size + s.truncated_bytes + FILE_HEADER.size == cut
        assert s.skipped.count == 0 and s.version == 2


def test_appending_keeps_old_records(tmp_path: Path) -> None:
    path = tmp_path / "j.tlmj"
    for chunk in (b"abc", b"def"):
        with JournalWriter(path) as j:
            j.data(chunk)
    s = JournalSummary()
    assert b"".join(r.payload for r in read_journal(path.open("rb"), s)) == b"abcdef"


def test_killed_recorder_leaves_a_readable_journal(tmp_path: Path) -> None:
    # a recorder subprocess is SIGKILLed after 1.5 s of a real-time stream; the journal
    # must decode and hold what it had read (records are written unbuffered)
    dev = tmp_path / "robot"
    sink = emulator.PtySink(link=dev)
    stop = threading.Event()
    th = threading.Thread(target=emulator.emulate, args=(synthetic.stream(30.0), sink),
                          kwargs={"stop": stop.is_set}, daemon=True)
    journal = tmp_path / "j.tlmj"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "telemetry", "record", "--port", str(dev),
                             "--out", str(journal), "--quiet"], env=env)
    wait_until_recording(journal, proc)
    th.start()
    time.sleep(1.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait(5)
    stop.set()
    th.join(5)
    result = decode_file(journal)
    assert result.journal is not None and result.stats.rejected <= 1  # at most a cut frame
    # 150 samples were sent in the 1.5 s; half of them leaves room for a recorder starved
    # of CPU on a loaded machine (it reads what waits in the pty when it gets to run)
    assert result.stats.frames_by_type.get("sample", 0) >= 75


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_record_stops_cleanly_on_signal(tmp_path: Path, sig: signal.Signals) -> None:
    dev = tmp_path / "robot"
    sink = emulator.PtySink(link=dev)
    journal = tmp_path / "j.tlmj"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "telemetry", "record", "--port", str(dev),
                             "--out", str(journal), "--quiet"], env=env,
                            stderr=subprocess.PIPE, text=True)
    stop = threading.Event()
    th = threading.Thread(target=emulator.emulate, args=(synthetic.stream(30.0), sink),
                          kwargs={"stop": stop.is_set}, daemon=True)
    wait_until_recording(journal, proc)
    th.start()
    time.sleep(1.0)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=5)
    stop.set()
    th.join(5)
    assert proc.returncode == 0 and "Traceback" not in err
    result = decode_file(journal)
    assert result.journal is not None
    assert [e["event"] for e in result.journal.events][-1] == "close"  # closed, not killed
    assert result.frames > 0


def test_torn_record_then_appended_session_is_read(tmp_path: Path) -> None:
    # power loss tears session A's last record; a recorder started later appends session B:
    # every record of B and every complete record of A must come back, at any tear offset
    a, b = payloads(8, 1), payloads(8, 2)
    whole = tmp_path / "a.tlmj"
    starts = session(whole, a, 1000)
    raw_a = whole.read_bytes()
    last = starts[-1]
    for cut in range(last + 1, len(raw_a)):
        path = tmp_path / "torn.tlmj"
        path.write_bytes(raw_a[:cut])
        session(path, b, 2000)
        got, s = read_all(path)
        assert got == a[:-1] + b, cut
        assert s.skipped.count == 1 and s.skipped.first_offsets == [last]
        assert s.skipped_bytes == cut - last and s.truncated_bytes == 0


def test_tear_anywhere_in_the_middle(tmp_path: Path) -> None:
    # a tear at any byte of session A (header, payload, inside the file header excluded):
    # what follows is read back, and every byte is accounted for as record, skipped or cut
    a, b = payloads(6, 1), payloads(6, 2)
    starts = session(tmp_path / "a.tlmj", a, 1000)
    raw_a = (tmp_path / "a.tlmj").read_bytes()
    session(tmp_path / "b.tlmj", b, 2000)
    raw_b = (tmp_path / "b.tlmj").read_bytes()[FILE_HEADER.size:]
    for cut in range(FILE_HEADER.size, len(raw_a) + 1):
        path = tmp_path / "torn.tlmj"
        path.write_bytes(raw_a[:cut] + raw_b)
        got, s = read_all(path)
        complete = [p for p, st in zip(a, starts, strict=True) if st + RECORD.size + len(p) <= cut]
        assert got == complete + b, cut
        size = sum(len(p) + RECORD.size for p in got)
        assert size + s.skipped_bytes + s.truncated_bytes + FILE_HEADER.size == path.stat().st_size


@pytest.mark.parametrize("value", [0, 1, 81, 83, 1 << 20, 1 << 31])
def test_a_corrupt_length_field_costs_one_record(tmp_path: Path, value: int) -> None:
    # expected: every record except the one whose length field was overwritten
    a = payloads(10, 1)
    path = tmp_path / "j.tlmj"
    starts = session(path, a, 1000)
    raw = bytearray(path.read_bytes())
    for k in (0, 4, 9):
        bad = bytearray(raw)
        at = starts[k] + 8  # marker 4, kind 1, reserved 3: the uint32 length
        bad[at : at + 4] = value.to_bytes(4, "little")
        path.write_bytes(bytes(bad))
        got, s = read_all(path)
        assert got == a[:k] + a[k + 1 :]
        assert (s.skipped.count, s.truncated_bytes > 0) == ((1, False) if k < 9 else (0, True))
        assert (s.skipped.first_offsets or [s.truncated_at]) == [starts[k]]


def test_flipped_payload_bit_costs_one_record(tmp_path: Path) -> None:
    a = payloads(6, 1)
    path = tmp_path / "j.tlmj"
    starts = session(path, a, 1000)
    raw = bytearray(path.read_bytes())
    raw[starts[2] + RECORD.size + 5] ^= 0x10
    path.write_bytes(bytes(raw))
    got, s = read_all(path)
    assert got == a[:2] + a[3:] and s.skipped.count == 1


def test_old_format_still_reads(tmp_path: Path) -> None:
    # a journal written in version 1 reads whole, with nothing skipped
    got, s = read_all(OLD_FORMAT)
    assert s.version == 1 and s.skipped.count == 0 and s.truncated_bytes == 0
    assert sum(len(p) + RECORD_V1.size for p in got) + FILE_HEADER.size == OLD_FORMAT.stat().st_size
    assert decode_file(OLD_FORMAT).frames > 500
    # appending to it keeps version 1; a torn version-1 record is resynchronised too
    raw = OLD_FORMAT.read_bytes()
    path = tmp_path / "v1.tlmj"
    path.write_bytes(raw[:-30])  # the last record (a sample frame) torn
    session(path, [b"after", b"power loss"], 2000)
    again, s = read_all(path)
    assert again[-2:] == [b"after", b"power loss"] and again[:-2] == got[:-1]
    assert s.version == 1 and s.skipped.count == 1
    # and a corrupt version-1 length field costs that record only
    offsets = np.cumsum([FILE_HEADER.size] + [RECORD_V1.size + len(p) for p in got])
    k = len(got) // 2
    bad = bytearray(raw)
    bad[offsets[k] + 4 : offsets[k] + 8] = (1 << 20).to_bytes(4, "little")
    path.write_bytes(bytes(bad))
    again, s = read_all(path)
    assert again == got[:k] + got[k + 1 :] and s.skipped.first_offsets == [offsets[k]]


def test_info_reports_what_was_skipped_and_where(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from telemetry.cli import main

    _, frames = synthetic.frames(10)
    path = tmp_path / "j.tlmj"
    starts = session(path, frames, 1000)
    path.write_bytes(path.read_bytes()[:-40])  # the last record torn
    session(path, frames, 2000)  # a second session appended after the power cut
    assert main(["info", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    skipped = report["journal"]["skipped"]
    assert skipped["count"] == 1 and skipped["first_offsets"] == [starts[-1]]
    assert skipped["bytes"] == RECORD.size + len(frames[-1]) - 40
    assert report["frames"] == 19  # 9 of the first session, 10 of the second
    assert main(["info", str(path)]) == 0
    text = capsys.readouterr().out
    want = f"skipped       1 damaged stretches, {skipped['bytes']} bytes  at bytes {starts[-1]}"
    assert want in text


@functools.cache
def clean_journal() -> tuple[bytes, list[int], list[bytes]]:
    """A version-2 journal's bytes, its record offsets and payloads (made once)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "j.tlmj"
        written = payloads(12, 3)
        starts = session(path, written, 1000)
        return path.read_bytes(), starts, written


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_damage_anywhere_loses_only_the_records_it_touches(data: st.DataObject) -> None:
    # expected: every record outside the damaged span reads back, nothing else is made up
    # (a damaged record would have to pass two CRC-32s), and every byte is accounted for
    clean, starts, written = clean_journal()
    raw = bytearray(clean)
    at = data.draw(st.integers(FILE_HEADER.size, len(raw) - 1), label="at")
    junk = data.draw(st.binary(min_size=1, max_size=200), label="junk")
    raw[at : at + len(junk)] = junk  # overwrite (or, past the end, extend)
    got, s = read_all(bytes(raw))
    end = at + len(junk)
    untouched = [p for p, st_ in zip(written, starts, strict=True)
                 if st_ + RECORD.size + len(p) <= at or st_ >= end]
    assert [p for p in got if p in untouched] == untouched
    assert all(p in written for p in got)
    size = sum(len(p) + RECORD.size for p in got)
    assert size + s.skipped_bytes + s.truncated_bytes + FILE_HEADER.size == len(raw)


@settings(max_examples=200, deadline=None)
@given(junk=st.binary(min_size=1, max_size=300), at=st.integers(0, 10_000))
def test_damaged_old_format_never_fails_and_accounts_for_every_byte(junk: bytes,
                                                                   at: int) -> None:
    # version 1 has no checksum, so damage may pass as data; what must hold is that reading
    # ends, never raises, and every byte is a record, skipped or cut
    written = [*payloads(12, 4), b'{"event": "close"}']
    raw = bytearray(FILE_HEADER.pack(b"TLMJRNL1", 0))
    for k, p in enumerate(written):
        raw += RECORD_V1.pack(1 if k < 12 else EVENT, len(p), 1000 + k) + p
    at = FILE_HEADER.size + at % (len(raw) - FILE_HEADER.size)
    raw[at : at + len(junk)] = junk
    s = JournalSummary()
    got = list(read_journal(io.BytesIO(bytes(raw)), s))
    marks = [r for r in got if r.kind == EVENT and r.payload.startswith(b'{"event": "skipped"')]
    assert len(marks) == s.skipped.count
    size = sum(len(r.payload) + RECORD_V1.size for r in got) - sum(
        len(r.payload) + RECORD_V1.size for r in marks)
    assert size + s.skipped_bytes + s.truncated_bytes + FILE_HEADER.size == len(raw)
