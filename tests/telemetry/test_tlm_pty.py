"""Emulate -> record -> decode over a real pseudo-terminal with real pyserial.

Expected values come from the same emulation written to a file (``FileSink``): the same
rows and seed give the same bytes, so a loss-free link must reproduce that decode exactly.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest

from telemetry import emulator, synthetic, wire
from telemetry.recorder import PortError, record
from telemetry.sources import decode_file


def reference(tmp_path: Path, seconds: float, link: emulator.Link) -> Path:
    path = tmp_path / "reference.bin"
    emulator.emulate(synthetic.stream(seconds), emulator.FileSink(path), link=link)
    return path


def run_pty(tmp_path: Path, seconds: float, link: emulator.Link, speed: float,
            faults: emulator.Faults = emulator.Faults(), rows: Iterable | None = None,  # noqa: B008
            header: wire.HeaderInfo | None = None, **rec_kw: float) -> Path:
    """Emulator in a thread on a pty (behind a symlink), recorder here; the journal path."""
    dev = tmp_path / "robot"
    sink = emulator.PtySink(link=dev)
    journal = tmp_path / "journal.tlmj"
    done = threading.Event()

    def emulate() -> None:
        try:
            source = synthetic.stream(seconds) if rows is None else rows
            emulator.emulate(source, sink, link=link, faults=faults, header=header,
                             speed=speed, start_delay=0.3)  # the recorder opens meanwhile
        finally:
            done.set()

    th = threading.Thread(target=emulate, daemon=True)
    th.start()
    record(str(dev), link.baud, journal, stop=done.is_set, seconds=60, **rec_kw)
    th.join(10)
    return journal


@pytest.mark.parametrize("baud", [115200, 921600])
def test_zero_loss_at_line_rate(tmp_path: Path, baud: int) -> None:
    # speed 0: the emulator sends as fast as the baud allows, the recorder's worst case
    link = emulator.Link(baud=baud)
    seconds = 3.0 if baud == 115200 else 6.0
    t0 = time.monotonic()
    journal = run_pty(tmp_path, seconds, link, speed=0.0)
    wall = time.monotonic() - t0
    got = decode_file(journal)
    want = decode_file(reference(tmp_path, seconds, link))
    assert got.stats.rejected == 0 and got.stats.dropped_frames == 0
    assert got.frames == want.frames == int(seconds * 100) + int(seconds)
    assert got.rows.tobytes() == want.rows.tobytes()
    assert got.journal is not None and got.journal.data_bytes == want.stats.bytes
    # the line-rate pacing is real: the bytes took at least bytes/(baud/10) of wall time
    assert wall >= 0.9 * want.stats.bytes / link.byte_rate


def test_real_time_stream(tmp_path: Path) -> None:
    link = emulator.Link(baud=115200)
    t0 = time.monotonic()
    journal = run_pty(tmp_path, 1.0, link, speed=1.0)
    assert time.monotonic() - t0 >= 0.95  # 1 s of stream took about 1 s of wall time
    got = decode_file(journal)
    assert got.stats.dropped_frames == 0 and got.stats.rejected == 0 and got.frames == 101


def test_disconnects_are_survived_and_marked(tmp_path: Path) -> None:
    link = emulator.Link(baud=921600)
    faults = emulator.Faults(disconnect_every_s=1.0, disconnect_s=0.3)
    journal = run_pty(tmp_path, 4.0, link, speed=2.0, faults=faults, retry_s=0.05)
    got = decode_file(journal)
    assert got.journal is not None
    events = [e["event"] for e in got.journal.events]
    n_disc = events.count("disconnect")
    assert n_disc >= 1 and events.count("reconnect") >= n_disc - 1
    # frames lost only inside disconnects, and nothing corrupted got through
    assert got.stats.rejects["crc_fail"].count == 0
    assert got.stats.events["seq_gap"].count <= n_disc
    want = decode_file(reference(tmp_path, 4.0, link))
    good = {int(s): r.tobytes() for s, r in zip(want.rows["seq"], want.rows, strict=True)}
    assert all(good[int(r["seq"])] == r.tobytes() for r in got.rows)
    assert got.frames > 0.3 * want.frames


def test_missing_port_is_a_port_error(tmp_path: Path) -> None:
    with pytest.raises(PortError, match="cannot open"):
        record(str(tmp_path / "no-such-tty"), 115200, tmp_path / "j.tlmj", seconds=0.1)
    assert not (tmp_path / "j.tlmj").exists()


def test_twin_rows_over_pty(tmp_path: Path) -> None:
    # the emulator's real row source: the PyBullet twin's closed loop (deterministic)
    from twin.loop import stream
    from twin.runlog import DTYPE

    twin_rows = np.array(list(stream(seconds=2.0)), dtype=DTYPE)
    link = emulator.Link(baud=115200)
    journal = run_pty(tmp_path, 2.0, link, speed=0.0, rows=iter(twin_rows),
                      header=emulator.header_from_twin())
    got = decode_file(journal)
    assert got.stats.rejected == 0 and got.stats.dropped_frames == 0
    assert len(got.rows) == len(twin_rows) == 200
    assert got.headers and got.headers[0].info.gains.shape == (2, 6)
    assert np.abs(got.headers[0].info.gains).sum() > 0  # the twin's LQR gain, not zeros
    # what the wire carries comes back at its wire precision (float32 duties)
    assert got.rows["t_us"].tolist() == twin_rows["t_us"].tolist()
    np.testing.assert_array_equal(got.rows["duty_rw"], twin_rows["duty_rw"].astype(np.float32))
    np.testing.assert_array_equal(got.rows["battery_v"], twin_rows["battery_v"].astype(np.float32))
    assert np.isnan(got.rows["true_roll"]).all()  # truth is twin-only


def test_emulate_to_a_serial_device(tmp_path: Path) -> None:
    # SerialSink opens a device path with pyserial; a pty slave is a real tty device, and
    # its master side here reads what a robot's UART would have put on the wire
    import os
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    link = emulator.Link(baud=921600)
    sink = emulator.SerialSink(os.ttyname(slave), link.baud)
    th = threading.Thread(target=emulator.emulate, args=(synthetic.stream(1.0), sink),
                          kwargs={"link": link, "speed": 0.0}, daemon=True)
    th.start()
    want = reference(tmp_path, 1.0, link).read_bytes()
    got = bytearray()
    end = time.monotonic() + 10
    while len(got) < len(want) and time.monotonic() < end:
        got += os.read(master, 4096)
    th.join(5)
    os.close(master)
    os.close(slave)
    assert bytes(got) == want
