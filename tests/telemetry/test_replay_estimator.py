"""Estimator and controller parity, and the ``telemetry replay`` CLI contract.

Expected values: the twin's own sensed log holds the estimates and duties its estimator
and controller produced from the logged readings, so replaying the readings through the
same code must reproduce them bit for bit in float64 (no tolerance); seeded from the
first row (warm-up not logged) the covariance recursion is data-independent, so the
replay is still exact.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from telemetry.cli import main
from telemetry.replay import ReplayError, from_table, replay
from telemetry.replay.parity import replay_estimator
from twin import runlog
from twin.loop import simulate
from twin.params import Params
from twin.sensed_loop import simulate_sensed

EXAMPLE = Path(__file__).resolve().parents[2] / "examples/logs/perturbed-rw-inertia.journal"


@pytest.mark.parametrize("warmup", [0.0, 1.0])
def test_twin_log_reproduced_exactly_in_float64(warmup):
    p = Params().replace({"estimator.warmup_s": warmup})
    rows = simulate_sensed(p, seconds=2.0, seed=3).rows
    x, u, init = replay_estimator(rows, p)
    assert init == ("reset" if warmup == 0 else "log")
    np.testing.assert_array_equal(x, runlog.states(rows, "est"))
    np.testing.assert_array_equal(u, np.column_stack([rows["duty_rw"], rows["duty_wheel"]]))
    r = replay(from_table(rows), "estimator", p)
    assert r.passed
    assert r.metric("estimator.roll.max_abs").value == 0.0
    assert r.metric("estimator.roll.first_divergence").value == -1


def test_float32_mode_matches_float32_firmware_not_float64():
    p32 = Params().replace({"estimator.float32": True, "estimator.warmup_s": 0.0})
    rows = simulate_sensed(p32, seconds=1.0, seed=4).rows
    x32, _, _ = replay_estimator(rows, p32)
    np.testing.assert_array_equal(x32, runlog.states(rows, "est"))
    x64, _, _ = replay_estimator(rows, p32.replace({"estimator.float32": False}))
    diff = np.nanmax(np.abs(x64 - runlog.states(rows, "est")))
    assert 0.0 < diff < 1e-3  # single-precision rounding, visible but small


def test_true_state_log_has_no_estimate():
    rows = simulate(Params(), seconds=0.2).rows
    with pytest.raises(ReplayError, match="no onboard estimate"):
        replay(from_table(rows), "estimator", Params())


def test_cli_json_contract_on_example_log(tmp_path, capsys):
    code = main(["replay", str(EXAMPLE), "--mode", "plant", "--out", str(tmp_path / "r"),
                 "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 4  # the perturbed robot fails thresholds
    assert doc["mode"] == "plant" and doc["passed"] is False
    assert isinstance(doc["lag_ms"], float)
    assert {"name", "value", "threshold", "passed"} <= set(doc["metrics"][0])
    assert "plant.rw_speed.h50ms.fit_pct" in doc["failed"]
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
