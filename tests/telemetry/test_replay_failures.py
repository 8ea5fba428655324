"""Every way a log cannot be replayed is one line on stderr and exit 2; no NaN passes.

The logs are a short firmware CSV (``firmware_csv.py``) broken one way each; the
expected message names what is wrong (the column, the rows, the time base).
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from telemetry.cli import main
from telemetry.replay import ReplayError, load_log, replay
from telemetry.replay.align import contiguous_segments
from telemetry.replay.metrics import Thresholds
from telemetry.replay.parity import parity_metrics
from tests.telemetry import firmware_csv
from twin import runlog

DATA = Path(__file__).resolve().parents[1] / "data" / "telemetry"


@pytest.fixture(scope="module")
def lines() -> list[str]:
    return firmware_csv.firmware_lines(firmware_csv.twin_run(seconds=1.0, seed=1).rows)


def broken(lines: list[str], how: str) -> list[str]:
    head, data = lines[0], lines[1:]
    cells = [r.split(",") for r in data]
    if how == "constant_time":
        cells = [["5", *c[1:]] for c in cells]
    elif how == "reversed_time":
        cells = cells[::-1]
    elif how == "one_row":
        cells = cells[:1]
    elif how == "short":  # shorter than one 200 ms plant window
        cells = cells[:15]
    elif how == "nan_roll":
        cells = [[c[0], "nan", *c[2:]] for c in cells]
    elif how == "inf_duty":
        cells = [[*c[:10], "inf", *c[11:]] for c in cells]
    return [head, *(",".join(c) for c in cells)]


CASES = [
    ("constant_time", "plant", "time does not advance: t_us is 5000 in every row"),
    ("reversed_time", "estimator", "time runs backwards in 99 of 99 steps"),
    ("one_row", "closed-loop", "the log has 1 row: too short to replay"),
    ("short", "plant", "no usable window: the longest contiguous segment has 15 rows, "
                       "a 200 ms window needs 21"),
    ("nan_roll", "plant", "plant mode needs est_roll: logged, but NaN or inf in all rows"),
    ("nan_roll", "closed-loop", "closed-loop mode needs est_roll: logged, but NaN"),
    ("inf_duty", "plant", "plant mode needs duty_rw: logged, but NaN or inf in all rows"),
]


@pytest.mark.parametrize(("how", "mode", "message"), CASES)
def test_one_line_exit_2(lines, tmp_path, capsys, how, mode, message):
    log = tmp_path / "fw.csv"
    log.write_text("\n".join(broken(lines, how)) + "\n", encoding="utf-8")
    cmap = tmp_path / "map.toml"
    cmap.write_text(firmware_csv.column_map(), encoding="utf-8")
    code = main(["replay", str(log), "--columns", str(cmap), "--mode", mode,
                 "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2
    assert err == f"telemetry replay: {err.split(': ', 1)[1]}" and err.count("\n") == 1
    assert message in err
    # the library refuses the same way without a numpy warning on the way
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ReplayError, match=re.escape(message)):
            replay(load_log(log, columns=cmap), mode)


def test_log_without_rates_or_gyro_names_what_is_missing(capsys, tmp_path):
    # the shipped printf log has an angle and one gyro axis, no encoders, no y gyro
    args = [str(DATA / "printf_log.csv"), "--columns", str(DATA / "printf_map.toml")]
    assert main(["replay", *args, "--mode", "plant", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "needs est_rw_speed: not in the log" in err and "imu_gy, enc_rw" in err
    assert main(["replay", *args, "--mode", "estimator", "--out", str(tmp_path)]) == 2
    assert "the log lacks imu_ax, imu_ay, imu_az, imu_gy" in capsys.readouterr().err
    assert main(["fit", *args, "--out", str(tmp_path / "f.toml")]) == 2
    assert "needs est_rw_speed" in capsys.readouterr().err


def test_segments_split_on_lost_rows_not_on_jitter():
    dt = 10_000
    # expected cut points by the stated rule: step <= 0 or >= 1.5 periods, seq not advancing
    t = np.array([0, 10_000, 21_000, 30_000, 39_000, 49_000, 69_000, 79_000, 79_000, 89_000])
    assert [(s.start, s.stop) for s in contiguous_segments(t, dt)] == [(0, 6), (6, 8), (8, 10)]
    seq = np.array([0, 1, 2, 4, 5, 6, 8, 9, 10, 10])  # a header frame between 2 and 4
    t2 = np.arange(10) * dt
    assert [(s.start, s.stop) for s in contiguous_segments(t2, dt, seq)] == [(0, 9), (9, 10)]


def test_estimator_parity_never_passes_a_non_finite_twin_estimate():
    rows = runlog.empty(5)
    for s in runlog.STATE_NAMES:
        rows[f"est_{s}"] = 0.0
    rows["duty_rw"] = rows["duty_wheel"] = 0.0
    x_twin = np.zeros((5, 6))
    x_twin[3, 1] = np.nan  # the twin's roll blew up at row 3
    metrics, notes = parity_metrics(x_twin, np.zeros((5, 2)), rows, Thresholds())
    roll = next(m for m in metrics if m.name == "estimator.roll.max_abs")
    assert roll.value == math.inf and not roll.passed
    assert any("non-finite in 1 rows, first at row 3" in n for n in notes)


@pytest.mark.parametrize("name", ["plant.roll.h50ms.fit_pct", "closed_loop.rms_roll.rel_diff",
                                  "closed_loop.fall_mismatch", "estimator.roll.max_abs",
                                  "align.lag_ms"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_gated_metric_never_passes(name, value):
    m = Thresholds().metric(name, value)
    assert m.threshold is not None and not m.passed
