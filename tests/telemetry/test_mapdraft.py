"""``telemetry columns``: the drafted column map is valid, and its guesses are the right ones.

Expected values come from two places: the shipped example's hand-written map
(examples/logs/firmware.columns.toml, written for examples/logs/firmware-nominal.csv),
and logs these tests print themselves from a twin run in units they choose (µs, rad, a
10-bit PWM, V), so the truth of every column is known.
"""

from __future__ import annotations

import json
import math
import random
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from telemetry.cli import EXIT_INPUT, EXIT_NO_FRAMES, EXIT_OK, EXIT_THRESHOLD, main
from telemetry.csvlog import load_column_map, parse_column_map
from telemetry.mapdraft import draft_column_map
from telemetry.sources import decode_file
from tests.telemetry import firmware_csv
from twin import runlog
from twin.tomlfile import read_toml

ROOT = Path(__file__).resolve().parents[2]
LOGS = ROOT / "examples" / "logs"
NOMINAL = LOGS / "firmware-nominal.csv"
SHIPPED_MAP = LOGS / "firmware.columns.toml"


@pytest.fixture(scope="module")
def nominal_draft(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("draft") / "draft.toml"
    assert main(["columns", str(NOMINAL), "-o", str(path)]) == EXIT_OK
    return path


def _by_source(cmap) -> dict[str, tuple]:
    return {c.source: (c.target, c.unit, abs(c.factor), c.resolution) for c in cmap.columns}


# --- the shipped example -------------------------------------------------------------

def test_draft_of_the_shipped_log_maps_what_the_hand_written_map_maps(nominal_draft):
    draft, shipped = load_column_map(nominal_draft), load_column_map(SHIPPED_MAP)
    # the same columns to the same targets, units, scales (1/255) and print steps
    assert _by_source(draft) == _by_source(shipped)
    # what the data cannot tell: the board's reversed y gyro, and the sensor facts
    flipped = {c.source for c in shipped.columns if c.sign == -1}
    assert flipped == {"gy"} and all(c.sign == 1 for c in draft.columns)
    assert draft.sensors == () and shipped.sensors != ()
    assert draft.ignore == frozenset()


def test_draft_says_what_it_guessed_and_what_to_check(nominal_draft):
    text = nominal_draft.read_text(encoding="utf-8")
    assert text.startswith("# DRAFT column map")
    for key in ("encoders.rw_counts_per_rev", "imu.gyro_range_dps", "imu.accel_range_g",
                "sign = -1"):
        assert key in text.split("[csv]")[0], key
    lines = {line.split("=")[0].strip(): line for line in text.splitlines()
             if "{ to =" in line}
    assert "# guessed from the name" in lines["ms"]
    assert "|max| = 132 <= 255: 8-bit PWM compare value?" in lines["pwm_r"]
    # the banner is kept as comments, and its encoder resolution offered, commented out
    assert "#     1: UNICYCLE fw 2.3.1" in text
    assert '# "encoders.rw_counts_per_rev" = 1000' in text


def test_draft_is_valid_for_info_and_reads_the_rows_the_shipped_map_reads(
        nominal_draft, capsys):
    reports = []
    for cmap in (nominal_draft, SHIPPED_MAP):
        assert main(["info", str(NOMINAL), "--columns", str(cmap), "--json"]) == EXIT_OK
        reports.append(json.loads(capsys.readouterr().out))
    # the calibration is the shipped map's only extra: the draft offers it commented out
    assert reports[0].pop("calibration") is None
    reports[1].pop("calibration")
    assert reports[0] == reports[1]
    assert reports[0]["frames"] == 1195 and reports[0]["banner_lines"] == 2


def _replay_warnings(log: Path, cmap: Path, out: Path, capsys) -> list[str]:
    code = main(["replay", str(log), "--columns", str(cmap), "--mode", "estimator",
                 "--out", str(out), "--no-progress"])
    assert code in (EXIT_OK, EXIT_THRESHOLD)
    printed = capsys.readouterr().err  # the replay prints its report on stderr
    warnings = json.loads((out / "metrics.json").read_text(encoding="utf-8"))["warnings"]
    assert all(f"WARNING {w}" in printed for w in warnings)
    return warnings


def test_replay_with_the_draft_names_the_flipped_axis_and_the_encoder_resolution(
        nominal_draft, tmp_path, capsys):
    warnings = _replay_warnings(NOMINAL, nominal_draft, tmp_path / "draft", capsys)
    assert len(warnings) == 2
    gyro, encoder = warnings
    # the board prints y reversed: the pitch turns against the integrated gyro
    assert "gyro y and est_pitch disagree" in gyro
    assert "likely sign (imu_gy mounted flipped: sign = -1" in gyro
    # the twin's 1320 counts assumed for a 1000-count encoder (the banner's "1000 cpr")
    assert "likely resolution" in encoder
    fits = int(encoder.split("about ")[1].split()[0])
    assert abs(fits - 1000) < 70  # the tolerance of test_replay_firmware's same check
    # the two fixes the warnings name, made in the draft: no warning left
    text = nominal_draft.read_text(encoding="utf-8")
    gy = next(line for line in text.splitlines() if line.startswith("gy "))
    fixed = text.replace(gy, gy.replace('unit = "count" }', 'unit = "count", sign = -1 }'))
    fixed = fixed.replace('# "encoders.rw_counts_per_rev"', '"encoders.rw_counts_per_rev"')
    assert fixed.count("sign = -1 }") == 1
    path = tmp_path / "fixed.toml"
    path.write_text(fixed, encoding="utf-8")
    assert _replay_warnings(NOMINAL, path, tmp_path / "fixed", capsys) == []


def test_suggested_calibration_banner_reads_the_printed_calibration(nominal_draft):
    text = nominal_draft.read_text(encoding="utf-8")
    block = text.split("# [calibration]\n", 1)[1]
    uncommented = text + "\n[calibration]\n" + "\n".join(
        line.removeprefix("# ") for line in block.splitlines()) + "\n"
    path = nominal_draft.with_name("calibrated.toml")
    path.write_text(uncommented, encoding="utf-8")
    cmap = load_column_map(path)
    assert cmap.calibration.banner.pattern == \
        read_toml(SHIPPED_MAP, "map", ValueError)["calibration"]["banner"]
    stats = decode_file(NOMINAL, column_map=cmap, keep_rows=False).stats
    # the banner's line 2: "calib gyro_off 100.0 -103.4 level 0.003 -0.097 deg"
    assert stats.calibration == {"cal_gyro_x": 100.0, "cal_gyro_y": -103.4,
                                 "cal_roll": 0.003, "cal_pitch": -0.097}
    assert stats.calibration_line == 2


def test_a_recorded_journal_of_the_lines_gives_the_same_draft(tmp_path):
    from telemetry.journal import JournalWriter

    journal = tmp_path / "fw.tlmj"
    data = NOMINAL.read_bytes()
    writer = JournalWriter(journal)
    for k in range(0, len(data), 37):  # serial reads split lines anywhere
        writer.data(data[k:k + 37], host_ns=k)
    writer.close()
    drafts = [draft_column_map(p).to_toml().split("\n", 1)[1] for p in (NOMINAL, journal)]
    assert drafts[0] == drafts[1]  # all but the first line, which names the file


# --- a log in other units ------------------------------------------------------------

PWM_10BIT = 1023
HEADER = ("t", "roll", "pitch", "gx", "gy", "gz", "ax", "ay", "az", "enc_r", "enc_w",
          "pwm_r", "pwm_w", "vbat", "loop_us")


@pytest.fixture(scope="module")
def other_units(tmp_path_factory) -> tuple[Path, np.ndarray]:
    """A twin run printed with time in µs, angles in rad (%.5f), a 10-bit PWM, the
    battery in V (%.3f), no unit in any name, and a column no table knows."""
    rows = firmware_csv.twin_run(seconds=4.0, seed=3).rows
    lines = ["fw 0.9 booting", "imu ok", ",".join(HEADER)]
    for r in rows:
        lines.append(",".join([
            str(int(r["t_us"])), f"{r['est_roll']:.5f}", f"{r['est_pitch']:.5f}",
            *(str(int(r[c])) for c in ("imu_gx", "imu_gy", "imu_gz", "imu_ax", "imu_ay",
                                       "imu_az", "enc_rw", "enc_wheel")),
            str(round(float(r["duty_rw"]) * PWM_10BIT)),
            str(round(float(r["duty_wheel"]) * PWM_10BIT)),
            f"{r['battery_v']:.3f}", "812"]))
    path = tmp_path_factory.mktemp("other") / "fw.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path, rows


def test_other_units_are_guessed_from_the_data(other_units):
    path, rows = other_units
    guesses = {c.name: c for c in draft_column_map(path).columns}
    # the twin's control period is 10 000 us, the step of the printed time
    assert (guesses["t"].target, guesses["t"].unit) == ("t_us", "us")
    assert "steps by 10000" in guesses["t"].reason
    # the roll of the paper's 5 degree release is within pi/2 either way: the gyro decides
    for name in ("roll", "pitch"):
        assert (guesses[name].unit, guesses[name].resolution) == ("rad", 1e-5), name
        assert "integrated gyro" in guesses[name].reason
    # the reaction wheel saturates after the release (|duty| = 1: 1023 printed)
    assert np.abs(rows["duty_rw"]).max() == 1.0
    assert guesses["pwm_r"].scale == 1 / PWM_10BIT and guesses["pwm_r"].resolution == 1
    assert "|max| = 1023: 10-bit PWM compare value?" in guesses["pwm_r"].reason
    assert (guesses["vbat"].unit, guesses["vbat"].target) == ("V", "battery_v")
    assert guesses["loop_us"].target is None


def test_the_draft_of_other_units_decodes_the_run(other_units, tmp_path):
    path, rows = other_units
    draft = tmp_path / "draft.toml"
    draft.write_text(draft_column_map(path).to_toml(), encoding="utf-8")
    cmap = load_column_map(draft)
    assert cmap.ignore == frozenset({"loop_us"})
    got = decode_file(path, column_map=cmap).rows
    assert len(got) == len(rows)
    for c in ("t_us", "imu_gx", "imu_gy", "imu_az", "enc_rw", "enc_wheel"):
        assert got[c].tolist() == rows[c].tolist(), c
    # within half of each print step
    for c, step in (("est_roll", 1e-5), ("est_pitch", 1e-5), ("battery_v", 1e-3),
                    ("duty_rw", 1 / PWM_10BIT), ("duty_wheel", 1 / PWM_10BIT)):
        assert np.max(np.abs(got[c] - rows[c])) <= step / 2 + 1e-12, c


def test_odd_layouts_still_give_a_valid_draft(tmp_path, capsys):
    # semicolons, a trailing delimiter, a time column no table knows (the first, and it
    # only grows), two names for one target, an encoder of no named motor, a unit given
    # in brackets
    lines = ["# exported by a logger", "clock;roll[deg];phi;enc;pwm_rw;"]
    lines += [f"{1000 + 10 * i};{0.5 * math.sin(i / 10):.2f};{0.5 * math.sin(i / 10):.2f};"
              f"{i};{i % 200};" for i in range(200)]
    log = tmp_path / "odd.csv"
    log.write_text("\n".join(lines) + "\n", encoding="utf-8")
    d = draft_column_map(log)
    assert d.delimiter == ";" and d.header_line == 2
    g = {c.name: c for c in d.columns}
    assert (g["clock"].target, g["clock"].unit) == ("t_us", "ms")
    assert (g["roll[deg]"].target, g["roll[deg]"].unit) == ("est_roll", "deg")
    assert g["roll[deg]"].resolution == 0.01
    assert g["phi"].target is None and "roll[deg]" in g["phi"].reason
    assert g["enc"].target is None and "enc_rw or enc_wheel" in g["enc"].reason
    draft = tmp_path / "odd.toml"
    assert main(["columns", str(log), "-o", str(draft)]) == EXIT_OK
    assert load_column_map(draft).ignore == frozenset({"phi", "enc", ""})  # "": after the last ;
    assert main(["info", str(log), "--columns", str(draft), "--json"]) == EXIT_OK
    assert json.loads(capsys.readouterr().out)["frames"] == 200


def test_a_long_banner_and_an_overlong_line_are_bounded(tmp_path):
    from telemetry.mapdraft import BANNER_SHOWN
    from telemetry.textlog import MAX_LINE

    lines = [f"boot message {i}" for i in range(500)] + ["x" * (3 * MAX_LINE), "ms,vbat_mv"]
    lines += [f"{10 * i},12000" for i in range(10)]
    log = tmp_path / "long.csv"
    log.write_text("\n".join(lines) + "\n", encoding="utf-8")
    d = draft_column_map(log)
    # the over-long line is read as a blank line (skipped, as csvlog skips blank lines)
    assert d.header_line == 502 and d.banner_lines == 500 and d.rows == 10
    assert len(d.banner) == BANNER_SHOWN and d.banner[0] == (1, "boot message 0")
    assert "... and 480 more" in d.to_toml()


# --- the command ---------------------------------------------------------------------

def test_stdout_by_default_and_no_overwrite_without_force(tmp_path, capsys):
    assert main(["columns", str(NOMINAL)]) == EXIT_OK
    out = capsys.readouterr().out
    assert out == draft_column_map(NOMINAL).to_toml()
    parse_column_map(tomllib.loads(out))  # the printed text is the map
    target = tmp_path / "map.toml"
    target.write_text("mine", encoding="utf-8")
    assert main(["columns", str(NOMINAL), "-o", str(target)]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "exists (--force replaces it)" in err
    assert target.read_text(encoding="utf-8") == "mine"
    assert main(["columns", str(NOMINAL), "-o", str(target), "--force"]) == EXIT_OK
    assert target.read_text(encoding="utf-8") == out


def _binary(path: Path) -> None:
    path.write_bytes(random.Random(7).randbytes(4096))


def _numbers_only(path: Path) -> None:
    path.write_text("1,2,3\n4,5,6\n", encoding="utf-8")


def _run_log(path: Path) -> None:
    runlog.write_csv(runlog.empty(2), path)


@pytest.mark.parametrize(("make", "message"), [
    (None, "no such file"),
    (_binary, "binary data, not a text log"),
    (_numbers_only, "no header line"),
    (lambda p: p.write_text("", encoding="utf-8"), "empty file"),
    (lambda p: p.write_text("\n\n", encoding="utf-8"), "no header line"),
    (_run_log, "a run-log CSV"),
    (lambda p: p.write_text("foo,bar\n1,2\n", encoding="utf-8"),
     "no column the draft can place (header line 1: foo, bar)"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, make, message):
    path = tmp_path / "log.csv"
    if make is not None:
        make(path)
    assert main(["columns", str(path), "-o", str(tmp_path / "out.toml")]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and err.startswith("telemetry columns:")
    assert not (tmp_path / "out.toml").exists()


# --- fuzzed logs: the draft is always a map the tools read ----------------------------

NAMES = ["ms", "t", "us", "time_ms", "roll", "roll_deg", "pitch_rad", "phi", "gx", "gy",
         "gz", "ax", "ay", "az", "enc_r", "enc_w", "enc", "pwm_r", "pwm_w", "duty", "vbat",
         "vbat_mv", "seq", "rpm_w", "roll_rate", "x", "loop_us", "true", "1e", "a b",
         "it's", 'q"uote', "ünï", "back\\slash", "roll[deg]", "gx (dps)", "ax_g"]
FIELDS = ["0", "-0", "1", "-1", "10", "255", "1023", "65536", "12017", "12.017", "0.001",
          "-3.14159", "1e3", "1e400", "-1e400", "nan", "inf", "x", "", "1000000000000000000000"]


@st.composite
def fuzzed_logs(draw) -> str:
    banner = draw(st.lists(st.sampled_from(["boot", "calib 1 2 3 4 deg", "enc 1000 cpr",
                                            "a,b", "#c", "", "1;2"]), max_size=3))
    delimiter = draw(st.sampled_from([",", ";", "\t"]))
    names = draw(st.lists(st.sampled_from(NAMES), min_size=1, max_size=6))
    numeric = st.sampled_from([f for f in FIELDS if f not in ("x", "", "nan", "inf")])
    rows = draw(st.lists(st.one_of(
        st.lists(numeric, min_size=len(names), max_size=len(names)),
        st.lists(st.sampled_from(FIELDS), min_size=1, max_size=len(names) + 1)),
        max_size=60))
    trailing = delimiter if draw(st.booleans()) else ""
    lines = [*banner, delimiter.join(names) + trailing]
    lines += [delimiter.join(r) + trailing for r in rows]
    return "\n".join(lines) + ("\n" if draw(st.booleans()) else "")


@settings(derandomize=True, deadline=None, database=None, max_examples=150,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(fuzzed_logs())
def test_fuzzed_logs_give_a_valid_draft_or_one_line(tmp_path_factory, capsys, text):
    d = tmp_path_factory.mktemp("fuzz")
    log, draft = d / "log.csv", d / "draft.toml"
    log.write_text(text, encoding="utf-8")
    code = main(["columns", str(log), "-o", str(draft)])
    err = capsys.readouterr().err
    assert code in (EXIT_OK, EXIT_INPUT) and err.count("\n") == 1, err
    if code == EXIT_INPUT:
        # the only refusals a text file can earn
        assert "no header line" in err or "no column the draft can place" in err
        return
    # valid as written: the map loads, and info reads the log with it (1: no row)
    load_column_map(draft)
    code = main(["info", str(log), "--columns", str(draft)])
    assert code in (EXIT_OK, EXIT_NO_FRAMES), capsys.readouterr().err
    capsys.readouterr()


def test_the_banner_guess_names_every_calibration_key_once() -> None:
    # the firmware's level calibration is these four header keys (telemetry.wire)
    from telemetry import mapdraft
    from telemetry.wire import CALIBRATION_KEYS

    assert sorted(mapdraft.CALIBRATION_ORDER) == sorted(CALIBRATION_KEYS)


def test_an_ambiguous_name_is_offered_its_first_motor(tmp_path: Path) -> None:
    from telemetry import mapdraft

    log = tmp_path / "amb.csv"
    log.write_text("ms,enc,pwm\n" + "".join(f"{10 * i},{i},{i % 7}\n" for i in range(50)))
    draft = mapdraft.draft_column_map(log)
    hints = {c.name: c.hint for c in draft.columns if c.target is None}
    assert hints == {"enc": '{ to = "enc_rw", unit = "count" }',
                     "pwm": '{ to = "duty_rw", unit = "-" }'}
