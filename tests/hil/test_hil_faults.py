"""A misbehaving firmware is caught, named, and costs nothing already journalled.

The firmwares are the small Python programs of ``misbehaving_firmware.py``: each answers
its first N frames correctly, then misbehaves in one way.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from telemetry.hil.link import ExecLink
from telemetry.hil.runner import HilResult, run_hil
from telemetry.sources import decode_file
from twin.params import Params
from twin.runlog import to_csv_text

from .conftest import MISBEHAVING, ROOT

N = 12
"""Frames answered correctly before the misbehaviour: past the boot phase below."""
SHORT_BOOT = dataclasses.replace(
    Params(), estimator=dataclasses.replace(Params().estimator, calibration_s=0.03,
                                            warmup_s=0.03))
"""3 frames on the jig, 3 held: the faults happen in the run phase, quickly."""


def _run(tmp: Path, behaviour: str, *, timeout_s: float = 5.0,
         seconds: float = 0.3) -> HilResult:
    cmd = f"{sys.executable} {MISBEHAVING} {behaviour} {N} {{port}}"
    return run_hil(ExecLink(cmd, tmp / "firmware.log"), tmp / "hil.tlmj", SHORT_BOOT,
                   seconds=seconds, timeout_s=timeout_s)


def _journal_keeps(tmp: Path, frames: int, commands: int) -> None:
    """The journal decodes to every frame sent and every command received before the
    fault, and its close event names the fault."""
    dec = decode_file(tmp / "hil.tlmj")
    assert dec.stats.frames_by_type.get("sample") == frames
    assert dec.stats.frames_by_type.get("command", 0) == commands
    assert dec.journal is not None
    (close,) = [e for e in dec.journal.events if e["event"] == "close"]
    assert close["fault"]


@pytest.mark.parametrize(("behaviour", "message", "journalled"), [
    ("crash", f"firmware exited with status 3 before answering frame {N + 1}", N),
    ("segv", f"firmware killed by signal SIGSEGV before answering frame {N + 1}", N),
    # the wrong answer is a valid command frame: journalled, and unmatched when decoded
    ("wrong", f"firmware answered frame {N + 2}, expected {N + 1}", N + 1),
    # the garbage is journalled too, and rejected when decoded
    ("garbage", f"firmware sent a malformed command after frame {N + 1}: not a frame", N),
])
def test_fault_is_named_and_the_journal_kept(tmp_path: Path, behaviour: str,
                                             message: str, journalled: int) -> None:
    r = _run(tmp_path, behaviour)
    assert r.fault is not None and r.fault.startswith(message)
    assert r.stats.frames == N + 1 and r.stats.commands == N
    assert len(r.rows) == N - 6  # the run rows before the fault (6 boot frames)
    _journal_keeps(tmp_path, N + 1, journalled)


def test_stalled_firmware_times_out(tmp_path: Path) -> None:
    r = _run(tmp_path, "stall", timeout_s=0.5)
    assert r.fault == f"firmware stopped answering: no command for frame {N + 1} within 0.5 s"
    assert r.stats.missing == 1
    _journal_keeps(tmp_path, N + 1, N)


def test_slow_firmware_changes_nothing_in_lockstep(tmp_path: Path) -> None:
    # 0.3 s per answer after frame N, within the timeout: lockstep waits, and the run is
    # byte for byte the prompt firmware's
    (tmp_path / "slow").mkdir(), (tmp_path / "prompt").mkdir()
    slow = _run(tmp_path / "slow", "late", timeout_s=2.0, seconds=0.1)
    prompt = _run(tmp_path / "prompt", "good", seconds=0.1)
    assert slow.fault is None and prompt.fault is None
    assert to_csv_text(slow.rows) == to_csv_text(prompt.rows)
    assert min(slow.stats.latencies_s[N:]) >= 0.3


def test_duplicate_answers_are_counted_late(tmp_path: Path) -> None:
    r = _run(tmp_path, "twice", seconds=0.2)
    assert r.fault is None
    # every frame after N is answered twice; each second answer is read before the next
    # frame's and dropped (the run's 20 frames + 6 boot = 26 frames, 26 - N duplicates,
    # the last one still in flight when the run ends)
    assert r.stats.late == 26 - N - 1
    assert r.stats.commands == r.stats.frames == 26


def test_cli_exit_code_and_one_line(tmp_path: Path) -> None:
    params = tmp_path / "short.toml"
    params.write_text("[estimator]\ncalibration_s = 0.03\nwarmup_s = 0.03\n")
    out = subprocess.run(
        [sys.executable, "-m", "twin", "hil", "--exec",
         f"{sys.executable} {MISBEHAVING} crash {N} {{port}}", "--seconds", "0.3",
         "--params", str(params), "--out", str(tmp_path / "run"), "--json"],
        capture_output=True, text=True, check=False, cwd=ROOT)
    assert out.returncode == 5
    assert out.stderr.strip().splitlines() == [
        f"hil: firmware exited with status 3 before answering frame {N + 1}"]
    summary = json.loads(out.stdout)
    assert summary["fault"].startswith("firmware exited") and summary["hil"]["commands"] == N
    assert np.isfinite(summary["peak_roll_deg"])  # twin simulate's figures of the rows made


def test_program_that_cannot_start_is_bad_input(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "twin", "hil", "--exec", "/nonexistent/firmware {port}",
         "--out", str(tmp_path)], capture_output=True, text=True, check=False, cwd=ROOT)
    assert out.returncode == 2
    assert out.stderr.startswith("hil: --exec: cannot start /nonexistent/firmware")
    assert "Traceback" not in out.stderr


def test_program_without_its_port_is_bad_input(tmp_path: Path) -> None:
    # without {port} the firmware cannot find the pseudo-terminal: refused before start
    out = subprocess.run(
        [sys.executable, "-m", "twin", "hil", "--exec", f"{sys.executable} {MISBEHAVING}",
         "--out", str(tmp_path)], capture_output=True, text=True, check=False, cwd=ROOT)
    assert out.returncode == 2
    assert out.stderr.startswith("hil: --exec ") and "no {port} in it" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
