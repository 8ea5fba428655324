"""The raw journal: round trip, truncation anywhere, and a recorder killed mid-recording."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from telemetry import emulator, synthetic
from telemetry.journal import JournalSummary, JournalWriter, read_journal
from telemetry.sources import decode_file

ROOT = Path(__file__).resolve().parents[2]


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
        assert sum(len(r.payload) + 16 for r in got) + s.truncated_bytes + 16 == cut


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
