"""A firmware printing CSV lines over a real pseudo-terminal: record, info, decode, replay load.

The firmware is a small Python program writing a boot banner, a header line and one CSV
line per 10 ms step to the pty master; ``telemetry record`` (a subprocess, real pyserial)
journals the slave side. Expected values come from the same text read as a file
(``read_csv_log``): a loss-free recording must reproduce that decode exactly. Host
receive times are checked against the journal records themselves.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tty
from pathlib import Path

import numpy as np
import pytest

from telemetry import synthetic
from telemetry.cli import main
from telemetry.csvlog import load_column_map, read_csv_log
from telemetry.journal import EVENT, JournalSummary, read_journal
from telemetry.replay import align
from telemetry.replay.logs import load_log
from tests.telemetry.test_tlm_journal import ROOT, wait_until_recording

STEPS = 300
STEP_S = 0.010 / 1.02
"""Host seconds per 10 ms control step: the MCU clock runs 2 % fast, as an MCU on its
internal RC oscillator may (datasheets allow 1-2 %), so the drift has a known value."""
DRIFT_PPM = 0.02e6

FIRMWARE = r"""
import os, sys, time
lines = open(sys.argv[1], "rb").read().splitlines()
step = float(sys.argv[2])
t0 = time.monotonic()
k = 0
for line in lines:
    if line[:1].isdigit():  # one data line per control step; messages in between
        delay = t0 + k * step - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        k += 1
    os.write(1, line + b"\r\n")
"""

MAP = """
[csv]
ignore = ["loop_us"]

[columns]
time_ms   = { to = "t_us", unit = "ms" }
roll      = { to = "est_roll", unit = "deg" }
roll_rate = { to = "est_roll_rate", unit = "deg/s" }
pitch     = { to = "est_pitch", unit = "deg" }
pitch_rate = { to = "est_pitch_rate", unit = "deg/s" }
rw_rpm    = { to = "est_rw_speed", unit = "rpm" }
wheel_rpm = { to = "est_wheel_speed", unit = "rpm" }
pwm_rw    = { to = "duty_rw", unit = "-", scale = 0.001 }
pwm_wheel = { to = "duty_wheel", unit = "-", scale = 0.001 }
vbat_mv   = { to = "battery_v", unit = "mV" }
"""


def firmware_text(path: Path) -> int:
    """Banner, header and data lines as the firmware prints them; the 1-based line number
    of the one bad line (a debug message the firmware printed in between)."""
    rows = synthetic.table(STEPS)
    lines = ["unicycle fw 0.3 (build 42)", "imu ok, enc ok, calibrating... done",
             "time_ms,roll,roll_rate,pitch,pitch_rate,rw_rpm,wheel_rpm,pwm_rw,pwm_wheel,"
             "vbat_mv,loop_us"]
    for r in rows:
        lines.append(
            f"{r['t_us'] // 1000},{np.rad2deg(r['est_roll']):.3f},"
            f"{np.rad2deg(r['est_roll_rate']):.2f},{np.rad2deg(r['est_pitch']):.3f},"
            f"{np.rad2deg(r['est_pitch_rate']):.2f},{r['est_rw_speed'] * 60 / 2 / np.pi:.1f},"
            f"{r['est_wheel_speed'] * 60 / 2 / np.pi:.1f},{round(r['duty_rw'] * 1000)},"
            f"{round(r['duty_wheel'] * 1000)},{round(r['battery_v'] * 1000)},812")
    bad_at = 3 + STEPS // 2
    lines.insert(bad_at, "imu: i2c timeout")
    path.write_text("\n".join(lines) + "\n")
    return bad_at + 1


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Record the firmware once for the tests of this module."""
    tmp = tmp_path_factory.mktemp("textfw")
    text = tmp / "printed.txt"
    bad_line = firmware_text(text)
    (tmp / "map.toml").write_text(MAP)
    master, slave = os.openpty()
    tty.setraw(slave)
    journal = tmp / "fw.tlmj"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    rec = subprocess.Popen([sys.executable, "-m", "telemetry", "record", "--port",
                            os.ttyname(slave), "--out", str(journal)], env=env,
                           stderr=subprocess.PIPE, text=True)
    try:
        wait_until_recording(journal, rec)
        fw = subprocess.run([sys.executable, "-c", FIRMWARE, str(text), str(STEP_S)],
                            stdout=master, timeout=30, check=True)
        assert fw.returncode == 0
        wait_until_drained(slave)
        rec.send_signal(signal.SIGINT)
        _, err = rec.communicate(timeout=10)
    finally:
        if rec.poll() is None:
            rec.kill()
        os.close(master)
        os.close(slave)
    return {"journal": journal, "text": text, "map": tmp / "map.toml", "stderr": err,
            "returncode": rec.returncode, "bad_line": bad_line, "tmp": tmp}


def wait_until_drained(slave: int, timeout: float = 5.0) -> None:
    """Until the recorder has read every byte waiting on the pty (seen empty twice)."""
    import fcntl
    import termios
    import time

    end = time.monotonic() + timeout
    empty = 0
    while empty < 2 and time.monotonic() < end:
        time.sleep(0.1)
        pending = int.from_bytes(fcntl.ioctl(slave, termios.FIONREAD, b"\0\0\0\0"), "little")
        empty = empty + 1 if pending == 0 else 0
    time.sleep(0.2)  # the recorder journals what it read before it is interrupted


def test_status_counts_lines_one_update_per_line_on_a_pipe(recording: dict) -> None:
    err = recording["stderr"]
    assert recording["returncode"] == 0 and "Traceback" not in err
    assert "\r" not in err  # stderr is a pipe: no carriage-return overwrites
    status = [ln for ln in err.splitlines() if " B " in ln]
    assert len(status) >= 2  # an update every 0.5 s over the ~3 s firmware run, one a line
    # banner 2 + header + 300 data + 1 debug line; the debug line is the one bad line
    assert f"{STEPS + 4} lines  1 bad lines" in status[-1], status[-1]
    assert "frames" not in status[-1] and "errors" not in status[-1]


def test_info_and_decode_read_the_text_journal(recording: dict, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    journal, cmap_path = str(recording["journal"]), str(recording["map"])
    want, want_stats = read_csv_log(recording["text"].open(), load_column_map(cmap_path))
    assert main(["info", journal, "--columns", cmap_path, "--json"]) == 0
    import json

    report = json.loads(capsys.readouterr().out)
    assert report["kind"] == "journal" and report["frames"] == STEPS == want_stats.rows
    assert report["banner_lines"] == 2 and report["lines"] == STEPS + 4
    assert report["bad_lines"] == {"count": 1, "first_lines": [recording["bad_line"]]}
    assert report["journal"]["skipped"]["count"] == 0 and report["journal"]["version"] == 2
    # every byte the firmware wrote was journalled (it ends each line with CR LF)
    printed = recording["text"].read_bytes()
    assert report["bytes"] == report["journal"]["data_bytes"] == len(printed) + printed.count(b"\n")
    out = tmp_path / "out.csv"
    assert main(["decode", journal, "--columns", cmap_path, "-o", str(out)]) == 0
    from twin import runlog

    got = runlog.read_csv(out)
    assert got.tobytes() == want.tobytes()  # nothing lost, nothing changed on the way
    # without the map: one clear line, exit 2 (not "no decodable frames")
    capsys.readouterr()
    assert main(["info", journal]) == 2
    assert "needs a column map" in capsys.readouterr().err


def test_replay_loader_keeps_host_receive_times(recording: dict) -> None:
    cmap = load_column_map(recording["map"])
    log = load_log(recording["journal"], columns=cmap)
    assert len(log.rows) == STEPS and log.host_s is not None and len(log.host_s) == STEPS
    # independent reference: walk the records, the host time of the record holding each
    # data line's newline (data lines start after banner 2 + header; the bad line skipped)
    ends: list[float] = []
    buf = b""
    with recording["journal"].open("rb") as fh:
        for rec in read_journal(fh, JournalSummary()):
            if rec.kind == EVENT:
                continue
            buf += rec.payload
            ends += [rec.host_ns * 1e-9] * rec.payload.count(b"\n")
    lines = buf.split(b"\n")[:-1]
    data = [k for k, ln in enumerate(lines) if k >= 3 and b"i2c" not in ln]
    np.testing.assert_array_equal(log.host_s, np.array(ends)[data])
    # the clock drift comes out of those times: 2 % fast by construction; the tolerance
    # allows ~2 ms of host wake-up jitter at the per-second minima over the 3 s log
    drift = align.estimate_drift(log.rows["t_us"], log.host_s)
    assert drift.ppm == pytest.approx(DRIFT_PPM, abs=2000)


def test_plant_replay_runs_on_the_text_journal(recording: dict) -> None:
    # the synthetic rows are no robot's physics, so only what the log carries is checked:
    # replay ran windows and its alignment took the drift from the host receive times
    import telemetry
    from telemetry.replay.api import replay

    log = telemetry.open_log(recording["journal"], columns=str(recording["map"]))  # front door
    result = replay(log, "plant", max_windows=4)
    assert result.metric("plant.windows").value >= 1
    assert result.metric("align.drift_ppm").value == pytest.approx(DRIFT_PPM, abs=2000)


def test_a_line_cut_by_damage_is_not_glued_to_the_next_session(tmp_path: Path) -> None:
    # session A's last record is torn by a power cut, session B is appended: the line
    # "3," before the damage and "7" after it must not become a row "3,7"
    from telemetry.csvlog import parse_column_map
    from telemetry.journal import JournalWriter
    from telemetry.textlog import read_text_journal

    path = tmp_path / "j.tlmj"
    with JournalWriter(path) as j:
        for k, chunk in enumerate([b"boot\nt,x\n1,2\n3,", b"4\n5,6\n"]):
            j.data(chunk, host_ns=1000 + k)
    path.write_bytes(path.read_bytes()[:-3])
    with JournalWriter(path) as j:
        j.data(b"7\n8,9\n", host_ns=2000)
    cmap = parse_column_map({"columns": {"t": {"to": "t_us", "unit": "us"},
                                         "x": {"to": "est_roll", "unit": "rad"}}})
    got = read_text_journal(path, cmap)
    assert got.rows["t_us"].tolist() == [1, 8] and got.rows["est_roll"].tolist() == [2.0, 9.0]
    assert got.host_s.tolist() == pytest.approx([1000e-9, 2000e-9], rel=1e-15)  # ns to s
    # "3," cut at the damage (line 4) and the orphan "7" (line 5) are bad lines
    assert got.stats.bad_lines.first_offsets == [4, 5] and got.stats.banner_lines == 1
    assert got.journal.skipped.count == 1


KV_MAP = {"csv": {"ignore": ["loop_us"]},
          "columns": {"t": {"to": "t_us", "unit": "ms"}, "roll": {"to": "est_roll", "unit": "deg"},
                      "vbat": {"to": "battery_v", "unit": "mV"}}}
KV_TEXT = (b"fw 0.3 booting\r\nimu ok\r\n"
           b"t=0 roll=-5.0 vbat=12010 loop_us=800\r\n"
           b"t=10 roll=-4.5 vbat=12000 loop_us=810\r\n"
           b"imu: i2c timeout\r\n"
           b"t=20 vbat=11990 loop_us=805\r\n"  # roll missing: bad
           b"t=30 loop_us=790 roll=-3.5 vbat=11980\r\n")  # any order
"""A firmware printing key=value lines; expected rows written out by hand below."""


@pytest.mark.parametrize("split", [1, 7, 64])
def test_key_value_lines_from_a_stream_split_anywhere(split: int) -> None:
    from telemetry.csvlog import parse_column_map
    from telemetry.textlog import LineCounter, TextLineDecoder

    dec = TextLineDecoder(parse_column_map(KV_MAP))
    counter = LineCounter()
    for k in range(0, len(KV_TEXT), split):
        dec.feed(KV_TEXT[k : k + split], host_ns=k)
        counter.feed(KV_TEXT[k : k + split])
    dec.finish()
    rows, host = dec.take_rows()
    assert rows["t_us"].tolist() == [0, 10_000, 30_000]
    np.testing.assert_allclose(rows["est_roll"], np.deg2rad([-5.0, -4.5, -3.5]), atol=1e-15)
    np.testing.assert_allclose(rows["battery_v"], [12.01, 12.0, 11.98], atol=1e-12)
    assert dec.stats.banner_lines == 2 and dec.stats.bad_lines.first_offsets == [5, 6]
    # each row's host time is that of the chunk holding its line's newline
    ends = [KV_TEXT.index(b"\n", KV_TEXT.index(f"t={t} ".encode())) for t in (0, 10, 30)]
    assert host.tolist() == [e // split * split for e in ends]
    # the recorder's map-free count, once data lines outnumber the others (as they soon
    # do): banner 2, bad 2 (the debug line and the line with a key missing have another
    # shape than the data's)
    counter.feed(b"t=40 roll=-3.0 vbat=11970 loop_us=800\r\n" * 5)
    assert (counter.lines, counter.banner_lines, counter.bad_lines) == (12, 2, 2)
