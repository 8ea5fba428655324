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


BANNER = "".join(f"boot: step {k} of the bring-up, sensors ok, wifi off\r\n" for k in range(200))
"""A boot banner of 10,690 bytes: more than the 4 KiB once used to tell text from frames."""


@pytest.mark.parametrize("banner_bytes", [0, 4096, len(BANNER)])
def test_frames_after_any_amount_of_leading_text(tmp_path: Path, banner_bytes: int) -> None:
    # expected: every frame of the same capture without the banner (the decoder resyncs at
    # the first 0x00 delimiter; the banner costs at most the one frame it runs into)
    from telemetry import emulator, synthetic
    from telemetry.sources import sniff

    plain = tmp_path / "plain.bin"
    emulator.emulate(synthetic.stream(2.0), emulator.FileSink(plain))
    capture = tmp_path / "capture.bin"
    capture.write_bytes(BANNER.encode()[:banner_bytes] + plain.read_bytes())
    assert sniff(capture) == "raw"
    got, want = decode_file(capture), decode_file(plain)
    assert got.kind == "raw" and got.rows.tobytes() == want.rows.tobytes()


def test_csv_is_recognised_by_its_header_line(tmp_path: Path) -> None:
    # a printf CSV behind a long banner, ending in the zero bytes a power cut can leave:
    # still text, decoded from its header line on, the banner counted, not fatal
    from telemetry.sources import sniff

    cmap = load_column_map(DATA / "printf_map.toml")
    path = tmp_path / "fw.csv"
    path.write_bytes(BANNER.encode() + LOG.read_bytes() + b"\x00" * 512)
    assert sniff(path, cmap) == "csv"
    want, _ = read_csv_log(LOG.open(), cmap)
    result = decode_file(path, column_map=cmap)
    assert result.rows.tobytes() == want.tobytes()
    assert result.stats.banner_lines == 200
    # the zero-filled tail is one last line that does not parse
    assert result.stats.bad_lines.count == 3
    # without a map the same file needs one: the error says so
    with pytest.raises(InputError, match="needs a column map"):
        decode_file(path)


def test_binary_bytes_without_a_zero_byte_are_not_text(tmp_path: Path) -> None:
    # random bytes 1..255 (no 0x00, so no frame delimiter either): control characters say
    # it is no text log, so it decodes as a raw stream with no frame (the CLI's exit 1)
    # rather than being refused as text that lacks a column map
    from telemetry.sources import sniff

    path = tmp_path / "noise.bin"
    path.write_bytes(np.random.default_rng(1).integers(1, 256, 4000, dtype=np.uint8).tobytes())
    assert sniff(path) == "raw"
    assert decode_file(path).frames == 0


def test_info_text_shows_what_its_json_counts(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    # the golden log with its time stepping back once (row 3 of 4): bad lines at 6 and 7 as
    # in test_golden_printf_log, one time reversal at row 3, both in text as in JSON
    import json

    from telemetry.cli import main

    path = tmp_path / "back.csv"
    path.write_text(LOG.read_text() + "35,-3.0,4.6,131,30,11980,0,3\n")
    args = ["info", str(path), "--columns", str(DATA / "printf_map.toml")]
    assert main([*args, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["time_backwards"] == 1 and report["time_backwards_rows"] == [3]
    assert report["bad_lines"] == {"count": 2, "first_lines": [6, 7]}
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "bad lines       2  at lines 6, 7" in text
    assert "time backwards  1  at rows 3" in text


CAL_BANNER = (r"calib (?P<cal_gyro_x>\S+) (?P<cal_gyro_y>\S+) "
              r"level (?P<cal_roll>\S+) (?P<cal_pitch>\S+)")
CAL_KEYS = {"cal_gyro_x": {"unit": "count"}, "cal_gyro_y": {"unit": "count", "sign": -1},
            "cal_roll": {"unit": "deg"}, "cal_pitch": {"unit": "mrad"}}
CAL_TEXT = ["fw 1.0", "calib 131.0 -262.0 level 0.5 -2.0", "t,x", "0,1", "10,2"]
"""A boot banner with a level calibration; the values below follow from it by hand."""
T_X = {"t": {"to": "t_us", "unit": "ms"}, "x": {"to": "est_roll", "unit": "deg"}}


def test_calibration_read_from_the_boot_banner() -> None:
    from telemetry.replay.calibration import from_text
    from twin.params import Params

    cmap = parse_column_map({"columns": T_X, "calibration": {"banner": CAL_BANNER, **CAL_KEYS}})
    rows, stats = read_csv_log(CAL_TEXT, cmap)
    assert len(rows) == 2 and stats.calibration_line == 2
    assert stats.calibration == {"cal_roll": 0.5, "cal_pitch": -2.0, "cal_gyro_x": 131.0,
                                 "cal_gyro_y": -262.0}
    params = Params()  # +-250 deg/s: 131 counts per deg/s; sensor axes = body axes
    cal = from_text(cmap.calibration, stats.calibration, params)
    # gyro: 131 counts = 1 deg/s; y printed reversed (sign -1): -262 counts -> +2 deg/s
    # (the datasheet's 131 LSB per deg/s; the twin's 32768 / 250 = 131.07 is 5e-4 off)
    assert np.degrees(cal.gyro_offset) == pytest.approx([1.0, 2.0], rel=1e-3)
    assert cal.level_offset == pytest.approx([np.radians(0.5), -2e-3], rel=1e-12)


def test_calibration_literal_values_and_a_banner_that_does_not_match() -> None:
    literal = {k: {**v, "value": 1.0} for k, v in CAL_KEYS.items()}
    cmap = parse_column_map({"columns": T_X, "calibration": literal})
    _, stats = read_csv_log(CAL_TEXT, cmap)
    assert stats.calibration == dict.fromkeys(CAL_KEYS, 1.0) and stats.calibration_line == 0
    other = parse_column_map({"columns": T_X, "calibration": {
        "banner": CAL_BANNER.replace("calib", "offsets"), **CAL_KEYS}})
    _, stats = read_csv_log(CAL_TEXT, other)
    assert stats.calibration is None


@pytest.mark.parametrize(
    ("calibration", "message"),
    [
        ({"banner": CAL_BANNER, **{k: v for k, v in CAL_KEYS.items() if k != "cal_roll"}},
         "needs all of"),
        ({"banner": CAL_BANNER, **CAL_KEYS, "cal_roll": {"unit": "count"}},
         r"cal_roll: unit 'count' does not fit"),
        ({"banner": "calib (?P<cal_roll>", **CAL_KEYS}, "not a regular expression"),
        ({"banner": "calib (?P<cal_roll>\\S+)", **CAL_KEYS}, r"give a 'value' or a group"),
        ({"banner": CAL_BANNER, **CAL_KEYS, "cal_pitch": {"unit": "deg", "sign": 2}},
         "sign must be 1 or -1"),
    ],
)
def test_bad_calibration_tables(calibration: dict, message: str) -> None:
    with pytest.raises(CsvMapError, match=message):
        parse_column_map({"columns": T_X, "calibration": calibration})


def test_resolution_is_the_print_step_in_run_log_units() -> None:
    cmap = parse_column_map({"columns": {
        **T_X, "x": {**T_X["x"], "resolution": 0.001},
        "pwm": {"to": "duty_rw", "unit": "-", "scale": 1 / 255, "resolution": 1}}})
    assert cmap.resolutions == pytest.approx({"est_roll": np.radians(0.001),
                                              "duty_rw": 1 / 255})
    with pytest.raises(CsvMapError, match="resolution must be a positive"):
        parse_column_map({"columns": {**T_X, "x": {**T_X["x"], "resolution": 0}}})


def test_a_non_finite_banner_calibration_is_refused(tmp_path: Path, capsys) -> None:
    # a firmware that prints "nan" did not calibrate: exit 2 with one line, as for a
    # binary header's non-finite cal_*
    from telemetry.cli import main

    path = tmp_path / "fw.csv"
    path.write_text("\n".join([CAL_TEXT[0], "calib 131.0 nan level 0.5 -2.0", *CAL_TEXT[2:]])
                    + "\n")
    cmap = tmp_path / "map.toml"
    keys = "\n".join(f'{k} = {{ unit = "{v["unit"]}" }}' for k, v in CAL_KEYS.items())
    cmap.write_text('[columns]\nt = { to = "t_us", unit = "ms" }\n'
                    'x = { to = "est_roll", unit = "deg" }\n'
                    f"[calibration]\nbanner = '{CAL_BANNER}'\n{keys}\n")
    code = main(["replay", str(path), "--columns", str(cmap), "--mode", "estimator",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "not a finite number in cal_gyro_y" in err[0]
