"""The ``telemetry`` command as a user runs it: contract keys, exit codes, one-line errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from telemetry.output import read_parquet
from twin import runlog

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def tlm(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([sys.executable, "-m", "telemetry", *args], env=ENV,
                          capture_output=True, text=True, timeout=60)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def one_line_error(proc: subprocess.CompletedProcess[str], code: int) -> str:
    assert proc.returncode == code
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def stream_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "s.bin"
    tlm("emulate", "--source", "synthetic", "--out", str(out), "--seconds", "5", "--seed", "7")
    return out


def test_emulate_is_deterministic(stream_file: Path, tmp_path: Path) -> None:
    again = tmp_path / "again.bin"
    tlm("emulate", "--source", "synthetic", "--out", str(again), "--seconds", "5", "--seed", "7")
    assert again.read_bytes() == stream_file.read_bytes()
    faulty = [tmp_path / f"f{i}.bin" for i in range(2)]
    for f in faulty:
        tlm("emulate", "--source", "synthetic", "--out", str(f), "--seconds", "5", "--seed",
            "7", "--corrupt-rate", "1e-3", "--drop-rate", "1e-3", "--disconnect-every", "1")
    assert faulty[0].read_bytes() == faulty[1].read_bytes() != stream_file.read_bytes()


def test_info_json_contract(stream_file: Path) -> None:
    info = json.loads(tlm("info", str(stream_file), "--json").stdout)
    for key in ("frames", "bytes", "duration_s", "crc_errors", "resyncs", "seq_gaps",
                "dropped_frames"):
        assert key in info
    # 5 s at 100 Hz: 500 samples + a header every 100 samples; duration 499 steps of 10 ms
    assert info["frames"] == 505 and info["bytes"] == stream_file.stat().st_size
    assert info["duration_s"] == pytest.approx(4.99)
    assert info["crc_errors"] == info["seq_gaps"] == info["dropped_frames"] == 0
    assert info["firmware"]["control_dt_us"] == 10000
    assert "frames" in tlm("info", str(stream_file)).stdout


def test_decode_csv_and_parquet_agree(stream_file: Path, tmp_path: Path) -> None:
    tlm("decode", str(stream_file), "-o", str(tmp_path / "t.csv"))
    tlm("decode", str(stream_file), "-o", str(tmp_path / "t.parquet"))
    a = runlog.read_csv(tmp_path / "t.csv")
    b = read_parquet(tmp_path / "t.parquet")
    assert len(a) == 500 and a.dtype == runlog.DTYPE
    assert a.tobytes() == b.tobytes()
    assert not list(tmp_path.glob("*.partial"))


def test_bad_inputs_get_one_line_and_an_exit_code(tmp_path: Path) -> None:
    msg = one_line_error(tlm("info", str(tmp_path / "missing.bin"), check=False), 2)
    assert "no such file" in msg
    (tmp_path / "empty.bin").write_bytes(b"")
    assert "empty file" in one_line_error(tlm("info", str(tmp_path / "empty.bin"), check=False), 2)
    garbage = tmp_path / "garbage.bin"
    # Seeded, so the run is repeatable: random bytes whose first line happens to read
    # as text (about 1 stream in 370, textlog.starts_with_text) get exit 2 instead.
    garbage.write_bytes(np.random.default_rng(20000).bytes(20000))
    proc = tlm("info", str(garbage), "--json", check=False)
    assert proc.returncode == 1 and json.loads(proc.stdout)["frames"] == 0
    one_line_error(tlm("decode", str(garbage), "-o", str(tmp_path / "x.csv"), check=False), 1)
    assert not (tmp_path / "x.csv").exists()
    one_line_error(tlm("decode", str(garbage), "-o", str(tmp_path / "x.xlsx"), check=False), 2)
    msg = one_line_error(tlm("record", "--port", str(tmp_path / "ttyNONE"), "--out",
                             str(tmp_path / "j.tlmj"), check=False), 3)
    assert "cannot open" in msg
    csv = ROOT / "tests" / "data" / "telemetry" / "printf_log.csv"
    assert "column map" in one_line_error(tlm("info", str(csv), check=False), 2)
    bad_map = tmp_path / "bad.toml"
    bad_map.write_text('[columns]\ntime_ms = { to = "t_us", unit = "furlong" }\n')
    assert "furlong" in one_line_error(
        tlm("decode", str(csv), "--columns", str(bad_map), "-o", str(tmp_path / "y.csv"),
            check=False), 2)


def test_parquet_without_pyarrow_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from telemetry import output

    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    with pytest.raises(output.OutputError, match="needs pyarrow"):
        output.format_of("x.parquet")


def test_ports_lists() -> None:
    assert isinstance(json.loads(tlm("ports", "--json").stdout), list)


def test_emulate_record_decode_commands_over_a_pty(tmp_path: Path) -> None:
    link = tmp_path / "robot"
    emu = subprocess.Popen(
        [sys.executable, "-m", "telemetry", "emulate", "--source", "synthetic", "--seconds",
         "2", "--speed", "0.5", "--baud", "921600", "--link", str(link), "--wait", "2"],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert emu.stdout is not None
    device = emu.stdout.readline().strip()  # the emulator prints the pty's device path
    assert device.startswith("/dev/")
    journal = tmp_path / "j.tlmj"
    rec = subprocess.Popen([sys.executable, "-m", "telemetry", "record", "--port", str(link),
                            "--baud", "921600", "--out", str(journal)],
                           env=ENV, stderr=subprocess.PIPE, text=True)
    emu.wait(60)
    time.sleep(0.5)
    rec.send_signal(signal.SIGINT)  # the user's Ctrl-C
    _, err = rec.communicate(timeout=30)
    assert rec.returncode == 0 and "frames" in err  # the status line
    info = json.loads(tlm("info", str(journal), "--json").stdout)
    # the recorder may open the pty after the stream began (interpreter start-up on a busy
    # machine); from its first frame on, nothing may be missing or damaged
    assert 0 < info["frames"] == 202 - info["first_seq"]
    assert info["dropped_frames"] == 0 and info["crc_errors"] == 0
    assert info["rejected_frames"] <= 1  # a frame cut by the start of the recording
    tlm("decode", str(journal), "-o", str(tmp_path / "t.csv"))
    k = info["first_seq"]  # frames 0 and 101 are the headers
    assert len(runlog.read_csv(tmp_path / "t.csv")) == 200 - (k - (k > 0) - (k > 101))

