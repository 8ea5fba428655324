"""Bad input anywhere is one line on stderr and its documented exit code.

Each case below was once a traceback, a wrong exit code, or a run that silently did
something other than asked (a tilt of 720° run as 0°, an impulse never applied, a
0-second run reported balanced). The expected codes are the README's exit-code tables,
which :func:`test_readme_tables_are_the_cli_codes` keeps equal to the CLI modules'.
The commands run in-process (``twin.cli.run``, ``telemetry.cli.main``); each refused case
ends before a simulation is built, so the file runs in a few seconds.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from telemetry import cli as tcli
from twin import cli as twin_cli
from twin import runlog

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--seconds", "0.05", "--no-plot", "--no-progress"]


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert "Traceback" not in err
    assert len(lines) == 1, err
    return lines[0]


def _twin(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = twin_cli.run(argv)
    return code, _one_line(capsys)


PARAMS = [  # the cases: a parameter file's text, and what the line must name
    ("[robot]\nrw_mass = 1e12\n", "robot.rw_mass: must be <= 100 kg"),
    ("[robot]\nrw_mass = 1e-300\n", "robot.rw_mass: must be >= 0.001 kg"),
    ("[robot]\ngravity = 1e300\n", "robot.gravity: must be <= 100 m/s^2"),
    ("[robot]\nrim_radius = 1000.0\n", "robot.rim_radius: must be <= 1 m"),
    ("[imu]\ngyro_noise_density = 1e300\n", "imu.gyro_noise_density: must be <= 10"),
    ("[timing]\nphysics_dt_us = 100000000000000000000\n", "timing.physics_dt_us: must be <="),
    ("[run]\nfall_angle_deg = 1e300\n", "run.fall_angle_deg: must be <= 85 deg"),
    ("[robot]\nrw_mass = nan\n", "robot.rw_mass: must be finite"),
    ("[robot]\nrw_mass = inf\n", "robot.rw_mass: must be finite"),
]


@pytest.mark.parametrize(("text", "message"), PARAMS)
def test_out_of_range_parameters_are_one_line_exit_2(tmp_path, capsys, text, message):
    f = tmp_path / "p.toml"
    f.write_text(text)
    code, line = _twin(["simulate", "--params", str(f), "--out", str(tmp_path), *SHORT],
                       capsys)
    assert code == twin_cli.EXIT_INPUT
    assert message in line
    assert "valid range" in line or "must be finite (" in line  # the range is named


CLI = [  # twin simulate options: what the line names
    (["--roll0", "inf"], "--roll0: must be a finite number, got inf"),
    (["--roll0", "nan"], "--roll0: must be a finite number, got nan"),
    (["--roll0", "720"], "--roll0: must be within (-30, 30) deg"),
    (["--roll0", "89"], "--roll0: must be within (-30, 30) deg"),
    (["--pitch0", "-31"], "--pitch0: must be within (-30, 30) deg"),
    (["--seed", "-1"], "--seed: must be in [0, 9223372036854775807], got -1"),
    (["--seconds", "1e-9"], "seconds: must be in [0.01, 3600] s"),
    (["--seconds", "1e9"], "seconds: must be in [0.01, 3600] s"),
    (["--seconds", "-1"], "--seconds: must be a positive number of seconds"),
]


@pytest.mark.parametrize(("args", "message"), CLI)
def test_out_of_range_options_are_one_line_exit_2(tmp_path, capsys, args, message):
    code, line = _twin(["simulate", "--out", str(tmp_path), "--no-plot", "--no-progress",
                        *args], capsys)
    assert code == twin_cli.EXIT_INPUT
    assert message in line


IMPULSE = "[[impulse]]\nkind = 'force'\nmagnitude = 1.0\ndirection = [1, 0, 0]\n"
SCENARIOS = [
    ("impulse = 5\n", "impulse: expected a list of tables"),
    ("duration = -5\n", "scenario.duration: must be in (0, 3600] s, got -5"),
    ("duration = 0\n", "scenario.duration: must be in (0, 3600] s, got 0"),
    ("duration = 1e5\n", "scenario.duration: must be in (0, 3600] s"),
    ("duration = 0.001\n", "seconds: must be in [0.01, 3600] s"),
    ("duration = 1.0\n" + IMPULSE + "t = -1\nduration = 0.05\n",
     "impulse[0].t: must be in [0, 1) s"),
    ("duration = 1.0\n" + IMPULSE + "t = 5.0\nduration = 0.05\n",
     "impulse[0].t: must be in [0, 1) s"),
    ("duration = 1.0\n" + IMPULSE + "t = 0.5\nduration = 1e-9\n",
     "impulse[0].duration: must be >= 0.001 s"),
    ("duration = 1.0\n" + IMPULSE + "t = 0.5\nduration = 0.05\nheight = -3\n",
     "impulse[0].height: must be in [-0.071, 0.53662] m"),
    ("[initial]\nroll_deg = 1e30\n", "initial.roll_deg: must be within ±1e+06"),
    ("[initial]\nroll_deg = 45\n", "initial.roll_deg: must be within (-30, 30) deg"),
    ("[initial]\nroll_rate = 1e5\n", "initial.roll_rate: must be within ±50 rad/s"),
]


@pytest.mark.parametrize(("text", "message"), SCENARIOS)
def test_bad_scenarios_are_one_line_exit_2(tmp_path, capsys, text, message):
    f = tmp_path / "s.toml"
    f.write_text(text)
    code, line = _twin(["simulate", "--scenario", str(f), "--out", str(tmp_path),
                        "--no-plot", "--no-progress"], capsys)
    assert code == twin_cli.EXIT_INPUT
    assert message in line


def _run_log_csv(path: Path, rows: int = 20) -> list[str]:
    table = runlog.empty(rows)
    table["t_us"] = np.arange(rows) * 10_000
    table["seq"] = np.arange(rows)
    path.write_text(runlog.to_csv_text(table))
    return path.read_text().splitlines()


def _edit_csv(path: Path, row: int, column: str, value: str) -> None:
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    fields = lines[row].split(",")
    fields[names.index(column)] = value
    lines[row] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("command", ["info", "decode", "replay"])
@pytest.mark.parametrize(("column", "value", "message"), [
    ("true_roll", "x" * 200_000, "line 6: longer than"),  # over csv's 131,072 limit
    ("seq", "1" + "0" * 30, "column seq (lines 2-21): a value is out of the range of int64"),
])
def test_broken_run_log_csvs_are_one_line_exit_2(tmp_path, capsys, command, column, value,
                                                 message):
    f = tmp_path / "log.csv"
    _run_log_csv(f)
    _edit_csv(f, 5, column, value)
    extra = {"info": [], "decode": ["-o", str(tmp_path / "o.csv")],
             "replay": ["--mode", "closed-loop", "--out", str(tmp_path / "r")]}[command]
    code = tcli.main([command, str(f), *extra])
    line = _one_line(capsys)
    assert code == tcli.EXIT_INPUT
    assert message in line


def test_record_refuses_a_negative_duration(tmp_path, capsys):
    code = tcli.main(["record", "--port", "/dev/null", "--out", str(tmp_path / "j"),
                      "--seconds", "-1"])
    assert code == tcli.EXIT_INPUT
    assert "--seconds: must be in (0, 604800], got -1" in _one_line(capsys)


FIT_LOG = ["examples/logs/firmware-nominal.csv", "--columns",
           "examples/logs/firmware.columns.toml", "--no-progress"]


@pytest.mark.parametrize(("args", "message"), [
    (["fit", *FIT_LOG, "--windows", "0"], "--windows: must be in [3, 1000000], got 0"),
    (["fit", *FIT_LOG, "--horizon-ms", "-5"], "--horizon-ms: must be in [1, 3600000], got -5"),
    (["fit", *FIT_LOG, "--horizon-ms", "5", "--method", "prediction"],
     "a window of 5 ms is shorter than one control period (10 ms)"),
    (["replay", *FIT_LOG, "--mode", "plant", "--max-windows", "0"],
     "--max-windows: must be in [1, 1000000], got 0"),
])
def test_fit_and_replay_window_options_out_of_range_are_one_line_exit_2(tmp_path, capsys,
                                                                      monkeypatch, args,
                                                                      message):
    """Once a numpy message (``--windows 0``, ``--max-windows -3``), a misleading one
    (``--max-windows 0``), or a fit of "0 ms" windows that exited 0 (``--horizon-ms 0``)."""
    monkeypatch.chdir(ROOT)
    out = ["--out", str(tmp_path / ("fit.toml" if args[0] == "fit" else "r"))]
    assert tcli.main([*args, *out]) == tcli.EXIT_INPUT
    assert message in _one_line(capsys)


@pytest.mark.parametrize(("args", "message"), [
    (["--port", "/dev/null", "--baud", "0"], "--baud: must be in [1, 100000000], got 0"),
    (["--exec", "true {port}", "--timeout", "-1"], "--timeout: must be in (0, 3600], got -1"),
    (["--exec", "true {port}", "--timeout", "nan"], "--timeout: must be a finite number"),
    (["--exec", "true {port}", "--hold", "-1"], "--hold: must be in [0, 1000000], got -1"),
])
def test_hil_options_out_of_range_are_one_line_exit_2(tmp_path, capsys, args, message):
    """Once exit 5, "the firmware failed" (a board at 0 baud, a wait of -1 s), or ignored."""
    code = tcli.main(["hil", *args, "--seconds", "0.1", "--out", str(tmp_path / "h")])
    assert code == tcli.EXIT_INPUT
    assert message in _one_line(capsys)


@pytest.mark.parametrize("command", [["replay", "--mode", "plant"], ["fit"]])
def test_a_bad_parameter_file_is_named_once(tmp_path, capsys, monkeypatch, command):
    monkeypatch.chdir(ROOT)
    bad = tmp_path / "p.toml"
    bad.write_text("[robot]\nrw_mass = 1e-300\n")
    out = ["--out", str(tmp_path / "o")]
    code = tcli.main([command[0], *FIT_LOG, *command[1:], "--params", str(bad), *out])
    line = _one_line(capsys)
    assert code == tcli.EXIT_INPUT
    assert line.count(str(bad)) == 1 and "robot.rw_mass: must be >= 0.001 kg" in line


def test_closed_loop_replay_of_infinities_is_exit_2(tmp_path, capsys):
    """Every float of the log infinite: there is no state to start the twin from."""
    f = tmp_path / "inf.csv"
    _run_log_csv(f)
    lines = f.read_text().splitlines()
    names = lines[0].split(",")
    ints = {c.name for c in runlog.COLUMNS if c.dtype.startswith("i")}
    rows = [",".join(v if n in ints else "inf" for n, v in zip(names, line.split(","),
                                                               strict=True))
            for line in lines[1:]]
    f.write_text("\n".join([lines[0], *rows]) + "\n")
    code = tcli.main(["replay", str(f), "--mode", "closed-loop", "--out",
                      str(tmp_path / "r")])
    line = _one_line(capsys)
    assert code == tcli.EXIT_INPUT, line
    assert "closed-loop mode needs est_" in line  # no finite estimate, none rebuildable


@pytest.mark.parametrize("bad", ["nan", "inf"])
def test_non_finite_header_calibration_is_refused(bad):
    """A calibration that never happened cannot make an estimator replay pass."""
    from telemetry.replay.calibration import from_header
    from telemetry.wire import CALIBRATION_KEYS, HeaderInfo

    params = dict.fromkeys(CALIBRATION_KEYS, 0.0)
    params[CALIBRATION_KEYS[0]] = float(bad)
    header = HeaderInfo(firmware="fw", params=params)
    with pytest.raises(ValueError, match=f"non-finite: {CALIBRATION_KEYS[0]} = {bad}"):
        from_header(header)


def test_an_unexpected_error_is_one_line_with_its_own_code(monkeypatch, capsys):
    def boom(args):
        raise RuntimeError("something the tools did not foresee")

    monkeypatch.setattr(twin_cli, "cmd_urdf", boom)
    code, line = _twin(["urdf"], capsys)
    assert code == twin_cli.EXIT_INTERNAL
    assert "unexpected error: RuntimeError" in line and "--debug" in line
    with pytest.raises(RuntimeError):  # --debug: the traceback
        twin_cli.run(["--debug", "urdf"])

    monkeypatch.setattr(tcli, "cmd_ports", boom)
    assert tcli.main(["ports"]) == tcli.EXIT_INTERNAL
    assert "--debug" in _one_line(capsys)


def _readme_table(title: str) -> dict[int, str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split(f"| `{title}` exit | meaning |", 1)[1].split("\n\n", 1)[0]
    return {int(m[1]): m[2] for m in re.finditer(r"^\| (\d+) \| (.+) \|$", block, re.M)}


@pytest.mark.parametrize(("title", "codes"), [("twin", twin_cli.EXIT_CODES),
                                              ("telemetry", tcli.EXIT_CODES)])
def test_readme_tables_are_the_cli_codes(title, codes):
    assert _readme_table(title) == codes


def test_the_cli_constants_are_in_their_tables():
    from telemetry.hil import commands as hil
    from telemetry.replay import commands as replay
    from twin.check import cli as check

    assert {check.EXIT_OK, check.EXIT_INPUT, check.EXIT_SIM, check.EXIT_FAILED} <= set(
        twin_cli.EXIT_CODES)
    assert replay.EXIT_THRESHOLD == tcli.EXIT_THRESHOLD
    assert (hil.EXIT_FELL, hil.EXIT_SIM, hil.EXIT_FIRMWARE) == (
        twin_cli.EXIT_FELL, twin_cli.EXIT_SIM, twin_cli.EXIT_FIRMWARE)


def test_every_numeric_parameter_has_a_stated_range_around_its_default():
    """Item 1 of the validation work: a number without a range is how 1e300 got in. The
    two full-scale settings are discrete sets instead (checked in ``Imu``)."""
    import dataclasses

    from twin.params import Params

    params = Params()
    discrete = {"imu.gyro_range_dps", "imu.accel_range_g"}
    for s in dataclasses.fields(params):
        section = getattr(params, s.name)
        for f in dataclasses.fields(section):
            name = f"{s.name}.{f.name}"
            if isinstance(f.default, bool) or not isinstance(f.default, int | float) \
                    or name in discrete:
                continue
            low, high = f.metadata.get("low"), f.metadata.get("high")
            assert low is not None and high is not None, name
            assert low <= getattr(section, f.name) <= high, name


def test_a_huge_integer_in_a_printf_csv_is_a_bad_value(tmp_path, capsys):
    """1e30 counts do not fit the run log's int64 encoder column: counted as a bad value
    (stored as 0, like a non-finite one), the rest of the log decodes."""
    import json

    src = (ROOT / "examples/logs/firmware-nominal.csv").read_text().splitlines()
    fields = src[4].split(",")
    fields[9] = "1" + "0" * 30  # enc_r
    src[4] = ",".join(fields)
    f = tmp_path / "fw.csv"
    f.write_text("\n".join(src) + "\n")
    code = tcli.main(["info", str(f), "--json", "--columns",
                      str(ROOT / "examples/logs/firmware.columns.toml")])
    report = json.loads(capsys.readouterr().out)
    assert code == tcli.EXIT_OK
    assert report["bad_values"] == {"count": 1, "first_rows": [1]}  # the second data row


@pytest.mark.parametrize("bad", ["nan", "inf"])
def test_estimator_replay_with_a_non_finite_header_calibration_is_exit_2(tmp_path, capsys,
                                                                         bad):
    """The issue's case end to end: a raw stream whose header's level calibration is not
    finite, replayed in estimator mode, is refused instead of compared."""
    from telemetry import emulator
    from telemetry.replay.calibration import twin_calibration
    from twin.loop import stream
    from twin.params import Params

    cal = twin_calibration(Params(), 0)
    level = np.array([float(bad), cal.level_offset[1]])
    header = emulator.header_from_twin(calibration=(level, cal.gyro_offset))
    f = tmp_path / "log.bin"
    emulator.emulate(stream(None, seconds=0.3, seed=0), emulator.FileSink(f), header=header,
                     speed=0.0, start_delay=0.0, seed=0)
    code = tcli.main(["replay", str(f), "--mode", "estimator", "--out", str(tmp_path / "r")])
    line = _one_line(capsys)
    assert code == tcli.EXIT_INPUT
    assert f"the header's level calibration is non-finite: cal_roll = {bad}" in line
