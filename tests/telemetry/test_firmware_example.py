"""The shipped firmware-style logs: what the script writes, and the docs' commands on them.

The logs in examples/logs/ are made by ``python -m telemetry.replay.firmware_example``
(docs/replay.md); the facts checked here are the ones that script puts in (its module
constants), so a changed script or a changed shipped file both show.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from telemetry.cli import main as telemetry_main
from telemetry.replay import firmware_example as fe

LOGS = Path(__file__).resolve().parents[2] / "examples" / "logs"
MAP = LOGS / "firmware.columns.toml"
NOMINAL, CHANGED, FALL = (LOGS / f"firmware-{k}.csv" for k in ("nominal", "changed", "fall"))
MAX_BYTES = 200_000
"""Each shipped log stays small (the repository carries it)."""


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = telemetry_main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_shipped_files_are_what_the_script_writes(tmp_path) -> None:
    fe.main([str(tmp_path), "--seconds", "12", "--seed", "3"])
    for name in ("firmware-nominal.csv", "firmware-changed.csv", "firmware-fall.csv",
                 "firmware.columns.toml"):
        assert (tmp_path / name).read_bytes() == (LOGS / name).read_bytes(), name
        assert (LOGS / name).stat().st_size < MAX_BYTES


def test_log_looks_like_a_firmware_printed_it() -> None:
    lines = NOMINAL.read_text().split("\n")
    assert lines[0].startswith("UNICYCLE fw") and lines[1].startswith("calib")
    assert lines[2].split(",") == list(fe.HEADER)
    rows = [ln.split(",") for ln in lines[3:-1]]
    assert all(len(r) == len(fe.HEADER) for r in rows)
    assert len(lines[-1].split(",")) < len(fe.HEADER)  # the cut last line
    pwm = np.array([[int(r[11]), int(r[12])] for r in rows])
    assert np.abs(pwm).max() <= fe.PWM_TOP
    assert FALL.read_text().rstrip("\n").endswith(fe.FALL_MARKER)


def test_info_counts_the_timestamp_irregularities(capsys) -> None:
    code, out, _ = run_cli(capsys, "info", str(NOMINAL), "--columns", str(MAP), "--json")
    assert code == 0
    rep = json.loads(out)
    ts = rep["timestamps"]
    # the script's clock: one 1 ms step, LOST_ROWS single rows lost, a late row now and
    # then (LATE_PRINT_P of the rows, some of them next to a lost row and so not jitter)
    assert ts["steps"] == 1
    assert ts["gaps"] == fe.LOST_ROWS and ts["missing_rows"] == fe.LOST_ROWS
    assert ts["reversals"] == 0 and ts["jitter"] > 0
    assert rep["banner_lines"] == 2 and rep["bad_lines"]["count"] == 1
    # the banner's calibration line, as printed (the map's [calibration])
    assert rep["calibration"]["line"] == 2
    assert set(rep["calibration"]["printed"]) == {"cal_roll", "cal_pitch", "cal_gyro_x",
                                                 "cal_gyro_y"}
    code, out, _ = run_cli(capsys, "info", str(NOMINAL), "--columns", str(MAP))
    assert "timestamps" in out and "1 steps" in out
    assert "calibration     cal_roll 0.003" in out


def test_decode_to_run_log(capsys, tmp_path) -> None:
    out = tmp_path / "nominal.csv"
    code, _, _ = run_cli(capsys, "decode", str(NOMINAL), "--columns", str(MAP), "-o", str(out))
    assert code == 0 and out.stat().st_size > 0


@pytest.mark.parametrize("mode", ["plant", "estimator", "closed-loop"])
def test_replay_each_mode_passes_the_nominal_log_and_reports_events(capsys, tmp_path,
                                                                    mode) -> None:
    # docs/replay.md: the nominal log exits 0 in every mode (estimator: the twin's own
    # filter and gains, the banner's calibration; plant and closed-loop: the calibrated
    # field-log thresholds)
    code, out, err = run_cli(capsys, "replay", str(NOMINAL), "--columns", str(MAP),
                             "--mode", mode, "--out", str(tmp_path), "--json")
    res = json.loads(out)
    assert code == 0, (err, res["failed"])
    ev = res["events"]
    assert ev["fell_at_s"] is None
    # the push near 8 s is found from the measurements (the script draws it within
    # PUSH_JITTER_S of PUSH_T_S; time since the first logged row)
    assert len(ev["disturbances_s"]) == 1
    assert abs(ev["disturbances_s"][0] - fe.PUSH_T_S) <= fe.PUSH_JITTER_S + 0.05
    assert "est_roll_rate" in " ".join(res["columns"]["rebuilt"])


def test_fallen_log_fails_closed_loop_and_reports_the_fall(capsys, tmp_path) -> None:
    code, out, _ = run_cli(capsys, "replay", str(FALL), "--columns", str(MAP),
                           "--mode", "closed-loop", "--out", str(tmp_path), "--json")
    assert code == 4
    res = json.loads(out)
    fell = res["events"]["fell_at_s"]
    assert fell is not None and abs(fell - (fe.PUSH_T_S + 0.3)) < fe.PUSH_JITTER_S + 0.3
    # the fall is the only gate it fails (the amplitude gates of field logs are gross)
    assert res["failed"] == ["closed_loop.fall_mismatch"]
    names = {m["name"] for m in res["metrics"]}
    assert "closed_loop.recovery_roll.log" not in names


def test_nominal_log_passes_plant_thresholds(capsys, tmp_path) -> None:
    code, out, _ = run_cli(capsys, "replay", str(NOMINAL), "--columns", str(MAP),
                           "--mode", "plant", "--out", str(tmp_path), "--json")
    assert code == 0, json.loads(out)["failed"]


def test_fit_runs_on_the_firmware_log(capsys, tmp_path) -> None:
    out = tmp_path / "fit.toml"
    code, stdout, err = run_cli(capsys, "fit", str(NOMINAL), "--columns", str(MAP),
                                "--windows", "6", "--out", str(out), "--json")
    assert code == 0, err
    res = json.loads(stdout)
    assert res["params"] and all(math.isfinite(e["value"]) for e in res["params"].values())
    assert out.is_file()


def test_the_banner_gives_the_firmware_calibration_to_print_precision() -> None:
    from telemetry.replay.logs import load_log

    run, _ = fe.make_log("nominal", 0.1, 3)  # the calibration precedes the run
    log = load_log(NOMINAL, MAP)
    params = fe.logged_params()
    cal = log.calibration_for(params)
    level, gyro = run.calibration
    assert cal.source == "banner line 2"
    # printed with 3 decimals in degrees and 1 decimal in counts: half a printed unit
    assert np.abs(cal.level_offset - level).max() <= math.radians(0.0005) + 1e-15
    assert np.abs(cal.gyro_offset - gyro).max() <= 0.05 / params.imu.gyro_lsb_per_rad_s


def test_estimator_parity_gates_by_print_resolution_and_fails_another_firmware() -> None:
    from telemetry.replay import replay
    from telemetry.replay.logs import load_log

    log = load_log(NOMINAL, MAP)
    params = fe.logged_params()
    same = replay(log, "estimator", params)
    assert same.passed
    by_name = {m.name: m for m in same.metrics}
    # the map's resolution: 0.001 deg for the angles, 1/255 for the duties; half of it
    # widens the default gates (1e-4 rad, 1e-3)
    assert by_name["estimator.roll.max_abs"].threshold == pytest.approx(
        1e-4 + math.radians(0.0005))
    assert by_name["controller.duty_rw.max_abs"].threshold == pytest.approx(
        1e-3 + 0.5 / fe.PWM_TOP)
    # the twin's filter reproduces the firmware's to about the print step (8.7e-6 rad)
    assert by_name["estimator.roll.max_abs"].value < 3 * math.radians(0.0005)
    # a firmware whose LQR was designed on a 10 % heavier reaction wheel: its duties
    # differ by ~0.02, its estimate not at all
    other_gains = replay(log, "estimator", params.replace(
        {"robot.rw_mass": 1.1 * params.robot.rw_mass}))
    assert {m.name for m in other_gains.failed} == {"controller.duty_rw.max_abs",
                                       "controller.duty_wheel.max_abs"}
    # a firmware whose Kalman filter assumes twice the gyro noise: its estimate differs
    other_filter = replay(log, "estimator", params.replace(
        {"imu.gyro_noise_density": 2 * params.imu.gyro_noise_density}))
    failed = {m.name for m in other_filter.failed}
    assert {"estimator.roll.max_abs", "estimator.pitch.max_abs"} <= failed


def test_estimator_parity_passes_through_the_fall(capsys, tmp_path) -> None:
    # after its fall the firmware stops the motors: the duties are compared before it
    code, out, err = run_cli(capsys, "replay", str(FALL), "--columns", str(MAP),
                             "--mode", "estimator", "--out", str(tmp_path), "--json")
    assert code == 0, (err, json.loads(out)["failed"])


def test_a_text_journal_carries_the_banner_calibration(tmp_path) -> None:
    # the same printed bytes recorded from a serial port (chunks split anywhere)
    from telemetry.journal import JournalWriter
    from telemetry.replay.logs import load_log

    data = NOMINAL.read_bytes()
    path = tmp_path / "fw.tlmj"
    with JournalWriter(path) as j:
        for k in range(0, len(data), 97):
            j.data(data[k:k + 97], host_ns=1_000_000 * k)
    params = fe.logged_params()
    from_journal = load_log(path, MAP).calibration_for(params)
    from_file = load_log(NOMINAL, MAP).calibration_for(params)
    assert from_journal.source == "banner line 2"
    np.testing.assert_array_equal(from_journal.level_offset, from_file.level_offset)
    np.testing.assert_array_equal(from_journal.gyro_offset, from_file.gyro_offset)


@pytest.mark.parametrize(("mode", "expected"), [("plant", 4), ("estimator", 0),
                                                ("closed-loop", 0)])
def test_changed_robot_exit_codes_as_documented(capsys, tmp_path, mode, expected) -> None:
    # docs/replay.md (Try it): plant replay catches this changed robot by its reaction
    # wheel's momentum balance (the script drew it 17.9 % heavier); its firmware is the
    # nominal one, so estimator parity passes; closed-loop statistics gate gross
    # differences only, and pass it
    code, out, err = run_cli(capsys, "replay", str(CHANGED), "--columns", str(MAP),
                             "--mode", mode, "--out", str(tmp_path), "--json")
    res = json.loads(out)
    assert code == expected, (err, res["failed"])
    if mode == "plant":
        assert res["failed"] == ["plant.rw_balance.inertia_pct"]
        run, _ = fe.make_log("changed", 0.1, 3)  # the shipped robot (seed 3)
        lo, hi = res["rw_balance"]["inertia_ci95"]
        assert lo <= run.robot["robot.rw_inertia"] <= hi


def test_fallen_log_in_plant_mode_reports_the_fall_and_passes(capsys, tmp_path) -> None:
    # docs/replay.md (Try it): a robot as built that was pushed over; the windows that
    # reach the fall are left out, the balance uses the rows before it
    code, out, err = run_cli(capsys, "replay", str(FALL), "--columns", str(MAP),
                             "--mode", "plant", "--out", str(tmp_path), "--json")
    res = json.loads(out)
    assert code == 0, (err, res["failed"])
    fell = res["events"]["fell_at_s"]
    assert fell is not None
    assert res["rw_balance"]["seconds"] <= fell
