"""Estimator and controller parity, and the ``telemetry replay`` CLI contract.

Expected values: the twin's own sensed log holds the estimates and duties its estimator
and controller produced from the logged readings, so replaying the readings through the
same code must reproduce them bit for bit in float64 (no tolerance), given the twin's
level calibration offsets; seeded from the first row (warm-up not logged) the covariance
recursion is data-independent, so the replay is still exact.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from telemetry import emulator, wire
from telemetry.cli import main
from telemetry.replay import ReplayError, calibration, from_table, load_log, replay
from telemetry.replay.calibration import twin_calibration
from telemetry.replay.parity import replay_estimator
from twin import runlog
from twin.loop import simulate
from twin.params import Params

EXAMPLE = Path(__file__).resolve().parents[2] / "examples/logs/perturbed-rw-inertia.journal"


@pytest.mark.parametrize("warmup", [0.0, 1.0])
def test_twin_log_reproduced_exactly_in_float64(warmup):
    # default level calibration (1 s) on: the twin's own offsets are applied
    p = Params().replace({"estimator.warmup_s": warmup})
    assert p.estimator.calibration_s > 0
    rows = simulate(p, seconds=2.0, seed=3).rows
    cal = twin_calibration(p, seed=3)
    assert np.all(cal.level_offset != 0) and np.all(cal.gyro_offset != 0)
    x, u, init = replay_estimator(rows, p, calibration=cal)
    assert init == ("reset" if warmup == 0 else "log")
    np.testing.assert_array_equal(x, runlog.states(rows, "est"))
    np.testing.assert_array_equal(u, np.column_stack([rows["duty_rw"], rows["duty_wheel"]]))
    r = replay(from_table(rows, calibration=cal), "estimator", p)
    assert r.passed
    assert r.metric("estimator.roll.max_abs").value == 0.0
    assert r.metric("estimator.roll.first_divergence").value == -1
    # without the offsets the replay is off by them, and says why
    r0 = replay(from_table(rows), "estimator", p)
    assert r0.metric("estimator.roll.max_abs").value > 0.0
    assert any("none in the log" in n for n in r0.notes)


def test_float32_mode_matches_float32_firmware_not_float64():
    p32 = Params().replace({"estimator.float32": True, "estimator.warmup_s": 0.0})
    rows = simulate(p32, seconds=1.0, seed=4).rows
    cal = twin_calibration(p32, seed=4)
    x32, _, _ = replay_estimator(rows, p32, calibration=cal)
    np.testing.assert_array_equal(x32, runlog.states(rows, "est"))
    x64, _, _ = replay_estimator(rows, p32.replace({"estimator.float32": False}),
                                 calibration=cal)
    diff = np.nanmax(np.abs(x64 - runlog.states(rows, "est")))
    assert 0.0 < diff < 1e-3  # single-precision rounding, visible but small


def test_calibration_travels_in_the_header(tmp_path):
    # emulator header -> journal -> load_log: the four offsets come back (float32)
    p = Params()
    cal = twin_calibration(p, seed=5)
    rows = simulate(p, seconds=1.0, seed=5).rows
    header = emulator.header_from_twin(p, (cal.level_offset, cal.gyro_offset))
    assert set(wire.CALIBRATION_KEYS) <= set(header.params)
    path = tmp_path / "log.bin"
    emulator.emulate(iter(rows), emulator.FileSink(path), header=header, speed=0.0)
    log = load_log(path)
    assert log.calibration is not None and log.calibration.source == "header"
    np.testing.assert_allclose(log.calibration.level_offset, cal.level_offset, rtol=1e-6)
    np.testing.assert_allclose(log.calibration.gyro_offset, cal.gyro_offset, rtol=1e-6)
    r = replay(log, "estimator", p)
    # float32 on the wire (estimates and offsets): parity to float32 rounding
    assert r.passed, [m.name for m in r.failed]
    assert r.metric("estimator.roll.max_abs").value < 1e-6
    # a header without them (an older firmware) still decodes; no calibration is known
    assert calibration.from_header(wire.HeaderInfo()) is None


def test_true_state_log_has_no_estimate():
    # a true-state log has neither raw readings nor an estimate: refused, naming them
    rows = simulate(Params(), seconds=0.2, sensors="truth").rows
    with pytest.raises(ReplayError, match="needs the raw IMU counts; the log lacks imu_ax"):
        replay(from_table(rows), "estimator", Params())


def test_cli_json_contract_on_example_log(tmp_path, capsys):
    # the thresholds for a robot equal to the twin (shipped with the example); the
    # calibrated field-log defaults fail this robot on its momentum balance alone, these
    # on seven fit gates too (docs/replay.md, "Try it")
    exact = EXAMPLE.parent / "exact-twin.thresholds.toml"
    code = main(["replay", str(EXAMPLE), "--mode", "plant", "--out", str(tmp_path / "r"),
                 "--thresholds", str(exact), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 4  # the perturbed robot fails them
    assert doc["mode"] == "plant" and doc["passed"] is False
    assert isinstance(doc["lag_ms"], float)
    assert {"name", "value", "threshold", "passed"} <= set(doc["metrics"][0])
    # the gates of the smoothed reference (telemetry/replay/metrics.py)
    assert {"plant.roll.h50ms.fit_pct", "plant.roll_rate.h50ms.fit_pct",
            "plant.roll_rate.h100ms.fit_pct", "sensors.gyro_x.fit_pct"} <= set(doc["failed"])
    # the example's MCU clock runs 40 ppm fast (telemetry/replay/example.py)
    assert 0.0 < doc["drift_ppm"] < 80.0
    assert (tmp_path / "r" / "report.html").is_file()


def test_cli_bad_threshold_file_one_line(tmp_path, capsys):
    bad = tmp_path / "t.toml"
    bad.write_text("thresholds = 3\n")
    code = main(["replay", str(EXAMPLE), "--mode", "plant", "--out", str(tmp_path / "r"),
                 "--thresholds", str(bad)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "[thresholds]" in err
