"""The reference C firmware in the loop, in lockstep over a pseudo-terminal."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from telemetry.hil.link import ExecLink
from telemetry.hil.runner import HilResult, run_hil
from telemetry.journal import DATA, JournalSummary, read_journal
from telemetry.sources import decode_file
from twin.loop import paper_scenario
from twin.metrics import summarize
from twin.params import Params
from twin.runlog import STATE_NAMES, to_csv_text
from twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
FLOAT32 = dataclasses.replace(Params(), estimator=dataclasses.replace(Params().estimator,
                                                                      float32=True))
"""The paper's parameters with the twin's estimator in single precision, as the firmware."""


def _run(firmware: Path, tmp: Path, **kw: object) -> HilResult:
    link = ExecLink(f"{firmware} {{port}}", tmp / "firmware.log")
    return run_hil(link, tmp / "hil.tlmj", FLOAT32, **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def tilt_run(firmware: Path, tmp_path_factory: pytest.TempPathFactory) -> HilResult:
    return _run(firmware, tmp_path_factory.mktemp("tilt"), seconds=10.0, seed=0,
                scenario=paper_scenario())


def _balanced(result: HilResult) -> None:
    assert result.fault is None and not result.fell
    s = summarize(result.rows, fell=result.fell, seconds=result.seconds,
                  rt_factor=result.rt_factor, params=result.params)
    # balanced = inside the 2 % band of the metric (twin.metrics.settling_time) before the
    # end, and upright at the end to a tenth of a degree (the sensors' residual bias
    # budget, tests/test_loop_sensors.py, is larger than what remains here)
    assert s["settling_roll_s"] is not None and s["settling_pitch_s"] is not None
    assert s["final_roll_deg"] < 0.1 and s["final_pitch_deg"] < 0.1


def test_c_firmware_balances_the_paper_tilt(tilt_run: HilResult) -> None:
    _balanced(tilt_run)
    st = tilt_run.stats
    # 1 s level calibration + 2 s hold + 10 s run at 100 Hz, every frame answered
    assert st.frames == st.commands == 1300 and st.late == st.missing == 0
    assert len(tilt_run.rows) == 1000


def test_c_firmware_duties_agree_with_the_python_controller(tilt_run: HilResult) -> None:
    # Same integer readings into both: the C firmware and the twin's estimator in float32
    # with the same DLQR (docs/hil.md, "Agreement with the Python controller"). They
    # differ only in rounding order, so the estimates agree to a few float32 ulps and the
    # firmware's integer PWM is the Python duty rounded to the same grid, or one count
    # off where the exact duty lies within that rounding of a half count.
    fw = tilt_run.firmware
    pwm_max = fw.run_commands[0].pwm_max
    pwm = np.array([c.pwm for c in fw.run_commands], dtype=float)
    python_pwm = np.rint(np.array(fw.shadow_duties) * pwm_max)
    assert np.abs(pwm - python_pwm).max() <= 1
    est_fw = np.array([c.est for c in fw.run_commands])
    est_py = np.column_stack([tilt_run.rows[f"est_{s}"] for s in STATE_NAMES])
    angles = [STATE_NAMES.index(n) for n in ("roll", "pitch", "roll_rate", "pitch_rate")]
    speeds = [STATE_NAMES.index(n) for n in ("rw_speed", "wheel_speed")]
    # tolerances: 100 float32 ulps at 1 rad (1.2e-7 each) for angles and rates; wheel
    # speeds (tens of rad/s, float64 in the twin) 100 ulps at 64 rad/s
    assert np.abs(est_fw[:, angles] - est_py[:, angles]).max() < 1.2e-5
    assert np.abs(est_fw[:, speeds] - est_py[:, speeds]).max() < 100 * 2.0**-18


def test_c_firmware_balances_the_diagonal_push(firmware: Path, tmp_path: Path) -> None:
    scenario = load_scenario(ROOT / "examples" / "scenarios" / "paper_fig7_diagonal_push.toml")
    _balanced(_run(firmware, tmp_path, seconds=scenario.duration, seed=0, scenario=scenario))


def _journal_bytes(path: Path) -> bytes:
    """Every byte a journal holds, both directions in order (host times left out)."""
    with path.open("rb") as fh:
        return b"".join(r.payload for r in read_journal(fh, JournalSummary())
                        if r.kind == DATA)


def test_lockstep_is_deterministic_and_journals_both_ways(firmware: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    ra = _run(firmware, a, seconds=1.0, seed=3)
    rb = _run(firmware, b, seconds=1.0, seed=3)
    assert to_csv_text(ra.rows) == to_csv_text(rb.rows)
    assert _journal_bytes(a / "hil.tlmj") == _journal_bytes(b / "hil.tlmj")
    da, db = decode_file(a / "hil.tlmj"), decode_file(b / "hil.tlmj")
    assert da.rows.tobytes() == db.rows.tobytes()
    # the journal decodes like a field log: every frame, each row with its command, the
    # 300 boot-phase rows (answered "calibrating") left out
    # headers: the twin's configuration, and the firmware's own after its calibration
    assert da.stats.frames_by_type == {"header": 2, "sample": 400, "command": 400}
    assert da.stats.commands_unmatched == 0 and da.stats.rejected == 0
    assert da.stats.boot_frames == 300 and len(da.rows) == 100
    run = da.rows
    assert np.array_equal(run["duty_rw"],
                          [c.duties[0] for c in ra.firmware.run_commands])
    assert np.array_equal(run["imu_ax"], ra.rows["imu_ax"])
    est = np.column_stack([run[f"est_{s}"] for s in STATE_NAMES])
    assert np.array_equal(est, np.array([c.est for c in ra.firmware.run_commands],
                                        dtype=np.float32))  # the firmware's estimate
    assert da.headers[0].info.firmware == "unicycle-twin"
    assert da.headers[-1].info.firmware == "unicycle_fw"
    assert set(da.headers[-1].info.params) == {"cal_roll", "cal_pitch", "cal_gyro_x",
                                               "cal_gyro_y"}
    assert len(ra.firmware.headers) == 1
    # ... so it replays like a field log: the twin's estimator and DLQR, with the
    # firmware's calibration from that header, reproduce the firmware's estimate and
    # duties within the replay's own thresholds (docs/replay.md)
    out = subprocess.run([sys.executable, "-m", "telemetry", "replay", str(a / "hil.tlmj"),
                          "--mode", "estimator", "--out", str(tmp_path / "replay")],
                         capture_output=True, text=True, check=False, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "calibration (header)" in out.stdout + out.stderr


def test_twin_hil_cli_runs_the_firmware(firmware: Path, tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "twin", "hil", "--exec", f"{firmware} {{port}}",
         "--seconds", "0.5", "--out", str(tmp_path), "--json"],
        capture_output=True, text=True, check=False, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    import json

    summary = json.loads(out.stdout)
    assert summary["hil"]["mode"] == "lockstep" and summary["hil"]["missing"] == 0
    assert summary["hil"]["frames"] == summary["hil"]["commands"] == 350
    assert summary["fell"] is False and summary["fault"] is None
    assert set(summary["hil"]["latency_ms"]) == {"p50", "p99", "max"}
    assert (tmp_path / "run.csv").is_file() and (tmp_path / "hil.tlmj").is_file()
