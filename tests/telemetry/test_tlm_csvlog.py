"""printf-CSV ingest through a TOML column map; mistakes are one clear error each."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from telemetry.csvlog import CsvMapError, load_column_map, parse_column_map, read_csv_log
from telemetry.sources import InputError, decode_file

DATA = Path(__file__).resolve().parents[1] / "data" / "telemetry"
LOG = DATA / "printf_log.csv"


def test_golden_printf_log() -> None:
    # expected: the numbers in printf_log.csv converted by hand (deg*pi/180, rpm*2pi/60, ...)
    rows, stats = read_csv_log(LOG.open(), load_column_map(DATA / "printf_map.toml"))
    assert stats.rows == 3
    # line 6 has a non-number, line 7 a missing field (1-based file line numbers)
    assert stats.bad_lines.count == 2 and stats.bad_lines.first_offsets == [6, 7]
    assert rows["t_us"].tolist() == [0, 10_000, 40_000]
    np.testing.assert_allclose(rows["est_roll"], np.deg2rad([-5.0, -4.5, -3.0]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(rows["est_wheel_speed"], [0, 2 * math.pi, math.pi], atol=1e-12)
    assert rows["imu_gx"].tolist() == [-131, -262, 131]
    np.testing.assert_allclose(rows["battery_v"], [12.01, 12.0, 11.98], atol=1e-12)
    np.testing.assert_allclose(rows["duty_rw"], [0.25, -0.5, 0.0], atol=1e-15)
    assert rows["seq"].tolist() == [0, 1, 2]
    assert np.isnan(rows["est_roll_rate"]).all() and np.isnan(rows["true_roll"]).all()
    assert stats.duration_s == pytest.approx(0.04)


def _map(**columns: dict) -> dict:
    return {"csv": {"ignore": ["loop_ms", "pitch_deg", "gx", "rpm_w", "vbat_mv", "pwm_rw"]},
            "columns": columns}


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (_map(time_ms={"to": "t_us", "unit": "deg"}), "unit 'deg' does not fit 'us'"),
        (_map(time_ms={"to": "time", "unit": "ms"}), "'time' is not a run-log column"),
        (_map(time_ms={"to": "t_us"}), "needs 'to' and 'unit'"),
        ({"csv": {}}, "needs a [columns] table"),
        (_map(time_ms={"to": "t_us", "unit": "ms"}, roll_deg={"to": "t_us", "unit": "s"}),
         "t_us mapped twice"),
    ],
)
def test_bad_maps(doc: dict, message: str) -> None:
    with pytest.raises(CsvMapError, match=message.replace("[", r"\[")):
        parse_column_map(doc)


def test_header_mismatches() -> None:
    cmap = parse_column_map(_map(time_ms={"to": "t_us", "unit": "ms"},
                                 yaw={"to": "est_roll", "unit": "deg"}))
    with pytest.raises(CsvMapError, match=r"line 2 lacks mapped column\(s\) yaw"):
        read_csv_log(LOG.open(), cmap)
    strict = parse_column_map({"columns": {"time_ms": {"to": "t_us", "unit": "ms"}}})
    with pytest.raises(CsvMapError, match="neither mapped nor in"):
        read_csv_log(LOG.open(), strict)


def test_text_log_without_map_is_a_clear_input_error() -> None:
    with pytest.raises(InputError, match="needs a column map"):
        decode_file(LOG)


def test_runlog_csv_needs_no_map(tmp_path: Path) -> None:
    from telemetry import synthetic
    from twin import runlog

    rows = synthetic.table(20)
    runlog.write_csv(rows, tmp_path / "run.csv")
    result = decode_file(tmp_path / "run.csv")
    assert result.kind == "csv" and result.rows.tobytes() == rows.tobytes()
