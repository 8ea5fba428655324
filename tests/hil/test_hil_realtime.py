"""Real-time mode against a board faked by a Python program behind a pseudo-terminal.

The twin opens the pseudo-terminal's slave with pyserial (``--port``), as it would a
board's USB serial port; the fake board holds the master side.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tty
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from telemetry.hil.link import SerialLink
from telemetry.hil.runner import HilResult, run_hil

from .conftest import MISBEHAVING
from .test_hil_faults import SHORT_BOOT

Board = Callable[[str, int], str]
"""Starts a fake board: (behaviour, N) -> the serial port to open."""


@pytest.fixture
def board() -> Iterator[Board]:
    procs: list[subprocess.Popen] = []
    slaves: list[int] = []

    def start(behaviour: str, n: int) -> str:
        master, slave = os.openpty()
        tty.setraw(slave)
        proc = subprocess.Popen([sys.executable, str(MISBEHAVING), behaviour, str(n),
                                 f"fd:{master}"], pass_fds=(master,))
        procs.append(proc)
        os.close(master)
        assert os.read(slave, 1) == b"\x00"  # the board is up (its ready byte)
        slaves.append(slave)  # kept open: a pty master reads EIO while no slave is open
        return os.ttyname(slave)

    yield start
    for proc in procs:
        proc.kill()
        proc.wait()
    for fd in slaves:
        os.close(fd)


def _run(path: str, tmp: Path, seconds: float, hold: int) -> HilResult:
    return run_hil(SerialLink(path, 921600), tmp / "hil.tlmj", SHORT_BOOT, seconds=seconds,
                   mode="realtime", hold_periods=hold)


def test_realtime_run_paces_and_measures_latency(board: Board, tmp_path: Path) -> None:
    r = _run(board("good", 0), tmp_path, seconds=0.5, hold=100)
    # hold 100 periods: on a busy machine a deadline may be missed now and then; the
    # run must still account for every frame
    assert r.fault is None
    st = r.stats
    assert st.frames == 56  # 6 boot frames + 50 run frames
    assert st.commands + st.missing == st.frames
    assert st.late <= st.missing
    lat = st.latency_ms()
    assert lat["max"] is not None and lat["max"] < 10.0  # in time = within the period
    # paced in real time: 56 periods of 10 ms take at least 0.55 s of wall time
    assert r.wall_seconds >= 0.55


def test_realtime_fail_safe_after_held_periods(board: Board, tmp_path: Path) -> None:
    r = _run(board("stall", 12), tmp_path, seconds=1.0, hold=5)
    # frames 13..17 missing and held, frame 18 one miss too many: motors off, run ends
    assert r.fault is not None
    assert r.fault.startswith("fail safe: no command for 6 periods in a row (last 5 "
                              "held), motors off at frame 18")
    assert r.stats.missing >= 6 and r.stats.frames == 18
