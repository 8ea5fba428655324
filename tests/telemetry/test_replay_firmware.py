"""Replay and fit of a log the twin did not write in its own schema: a firmware's printf CSV.

The log (``firmware_csv.py``) is the twin's sensed run printed as a firmware prints it:
ms, degrees, raw counts with the y gyro flipped, a 1000-count encoder, PWM ±255, mV, and
no rates or wheel speeds. Expected values come from the same run in the twin's own
schema (the run-log table without its true state), which the replay already handles:
the firmware log can differ from it only by what printing loses (1/255 duty steps,
1e-4 degree angles, whole ms) and by the rebuilt rates (gyro minus one constant offset
instead of the onboard filter's running bias).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from telemetry.cli import main
from telemetry.csvlog import CsvMapError, parse_column_map
from telemetry.fit import fit
from telemetry.replay import from_table, load_log, replay
from telemetry.replay.api import prepare
from telemetry.replay.rebuild import rebuild
from tests.telemetry import firmware_csv
from twin import runlog
from twin.params import Params

REBUILT = ["est_roll_rate", "est_pitch_rate", "est_rw_speed", "est_wheel_speed"]


@pytest.fixture(scope="module")
def run() -> np.ndarray:
    return firmware_csv.twin_run(seconds=4.0, seed=3).rows


@pytest.fixture(scope="module")
def logs(run, tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    """The firmware log with the right map, the twin's default cpr, a forgotten flip."""
    out = {}
    for name, options in (("right", {}), ("default_cpr", {"cpr": None}),
                          ("no_flip", {"flip_gy": False})):
        d = tmp_path_factory.mktemp(name)
        out[name] = firmware_csv.write_firmware_log(d, run, **options)
    return out


def own_schema(rows: np.ndarray) -> np.ndarray:
    """The run as a field log in the twin's own schema: everything but the truth."""
    out = rows.copy()
    for s in runlog.STATE_NAMES:
        out[f"true_{s}"] = np.nan
    return out


# --- the column map ------------------------------------------------------------------

def test_map_sign_list_and_sensor_facts(run, logs):
    log = load_log(*logs["right"])
    # expected: the twin's own counts (the printed gy was negated; sign = -1 undoes it)
    assert log.rows["imu_gy"].tolist() == run["imu_gy"].tolist()
    # duties printed as integers of 1/255: within half a step of the twin's
    assert np.max(np.abs(log.rows["duty_rw"] - run["duty_rw"])) <= 0.5 / 255 + 1e-12
    assert log.sensors["encoders.rw_counts_per_rev"] == firmware_csv.ROBOT_CPR
    params, notes = log.sensor_params(Params())
    assert params.encoders.rw_counts_per_rev == firmware_csv.ROBOT_CPR
    assert "parameters had 1320" in notes[0]
    # one printed column into two run-log columns
    cmap = parse_column_map({"columns": {"enc": {"to": ["enc_rw", "enc_wheel"],
                                                 "unit": "count", "sign": -1}}})
    assert [(c.target, c.factor) for c in cmap.columns] == [("enc_rw", -1.0),
                                                            ("enc_wheel", -1.0)]


@pytest.mark.parametrize(("sensors", "message"), [
    ({"encoders.rw_counts_per_rev": 0}, "encoders.rw_counts_per_rev: must be > 0"),
    ({"imu.gyro_range_dps": 300}, "gyro_range_dps: must be one of"),
    ({"encoders.cpr": 1000}, "encoders.cpr: unknown parameter"),
    ({"robot.rw_inertia": 0.02}, "robot.rw_inertia: expected a name in imu"),
])
def test_bad_sensor_facts_are_one_line_naming_the_field(sensors, message):
    doc = {"columns": {"t": {"to": "t_us", "unit": "ms"}}, "sensors": sensors}
    with pytest.raises(CsvMapError, match=message) as err:
        parse_column_map(doc)
    assert "\n" not in str(err.value)


def test_bad_sign_is_refused():
    with pytest.raises(CsvMapError, match="sign must be 1 or -1"):
        parse_column_map({"columns": {"t": {"to": "t_us", "unit": "ms", "sign": 2}}})


# --- rebuilding and the modes --------------------------------------------------------

def test_plant_replay_rebuilds_and_matches_the_own_schema_log(run, logs, tmp_path):
    log_path, map_path = logs["right"]
    code = main(["replay", str(log_path), "--columns", str(map_path), "--mode", "plant",
                 "--out", str(tmp_path / "r"), "--json"])
    assert code in (0, 4)
    doc = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert doc["columns"]["rebuilt"] == REBUILT
    assert {"est_roll", "est_pitch", "imu_gx", "imu_gy", "enc_rw"} <= set(
        doc["columns"]["used"])
    assert not doc["warnings"]
    fw = {m["name"]: m["value"] for m in doc["metrics"]}
    own = replay(from_table(own_schema(run)), "plant", firmware_csv.robot_params())
    # tolerance: 3 points of fit, several times the printing losses measured on this
    # log (87.96 vs 87.99 % rw_speed, 77.2 vs 77.6 % roll rate at 50 ms)
    for name in ("plant.rw_speed.h50ms.fit_pct", "plant.roll_rate.h50ms.fit_pct"):
        assert fw[name] == pytest.approx(own.metric(name).value, abs=3.0), name
    assert fw["plant.rw_speed.h50ms.fit_pct"] > 80.0


def test_wrong_encoder_resolution_warns_naming_it(logs):
    prep = prepare(load_log(*logs["default_cpr"]), Params())
    # expected ratio 1320 / 1000 = 1.32: the warning names the resolution and ~1000
    assert len(prep.warnings) == 1 and "likely resolution" in prep.warnings[0]
    fits = int(prep.warnings[0].split("about ")[1].split()[0])
    assert abs(fits - firmware_csv.ROBOT_CPR) < 50


def test_forgotten_sign_flip_warns_naming_it(logs):
    prep = prepare(load_log(*logs["no_flip"]), Params())
    assert len(prep.warnings) == 1
    assert "likely sign" in prep.warnings[0] and "imu_gy" in prep.warnings[0]


def test_right_map_does_not_warn(logs):
    prep = prepare(load_log(*logs["right"]), Params())
    assert prep.warnings == []
    # every ratio inside the bound, each a number (none skipped for lack of data)
    assert set(prep.rebuilt.rebuilt) == set(REBUILT)
    assert len([k for k, v in prep.consistency.ratios.items() if math.isfinite(v)]) == 3


def test_estimator_replay_compares_the_logged_angles_only(logs):
    r = replay(load_log(*logs["right"]), "estimator")
    names = {m.name for m in r.metrics}
    assert "estimator.roll.max_abs" in names and "estimator.roll_rate.max_abs" not in names
    # the twin's filter, seeded from rebuilt rates and an estimated calibration, follows
    # the logged angle to well under the onboard estimate's own error (0.3 deg RMS from
    # the truth in such runs); 0.2 deg is a sanity bound, parity itself is gated at 1e-4
    for angle in ("roll", "pitch"):
        assert r.metric(f"estimator.{angle}.rms").value < math.radians(0.2)
    assert any("calibration (estimated)" in n for n in r.notes)
    assert any("not compared (not in the log): rw_speed, roll_rate" in n for n in r.notes)


def test_closed_loop_runs_the_sensed_loop_and_says_so(logs):
    r = replay(load_log(*logs["right"]), "closed-loop")
    assert any("sensed loop, because the log has raw IMU readings" in n for n in r.notes)
    twin = [m for m in r.metrics if m.name.endswith(".twin")]
    assert twin and all(math.isfinite(m.value) for m in twin)
    assert r.metric("closed_loop.twin_fell").value == 0.0


def test_closed_loop_of_a_true_state_table_says_which_loop(run):
    rows = run.copy()
    for c in ("imu_ax", "imu_ay", "imu_az", "imu_gx", "imu_gy", "imu_gz"):
        rows[c] = 0
    r = replay(from_table(rows[:100]), "closed-loop", firmware_csv.robot_params())
    assert any("true-state loop, because the log has no raw IMU readings" in n
               for n in r.notes)


def test_fit_on_the_firmware_log(logs):
    result = fit(load_log(*logs["right"]), windows=8)
    assert result.columns["rebuilt"] == REBUILT
    j_r = result.estimate("robot.rw_inertia")
    # truth is Table I's J_r (the helper's robot is Table I): inside the stated 95 %
    # interval, and that interval no wider than +-50 % (4 s of log, 8 windows)
    truth = Params().robot.rw_inertia
    assert j_r.ci95[0] <= truth <= j_r.ci95[1], j_r
    assert j_r.ci95[1] - j_r.ci95[0] < truth


# --- rebuild details -----------------------------------------------------------------

def still_then_moving(n: int = 120, still: int = 60) -> np.ndarray:
    rows = runlog.empty(n)
    rows["t_us"] = np.arange(n) * 10_000
    rows["seq"] = np.arange(n)
    rows["imu_gx"], rows["imu_gy"] = 262, -131  # +2 and -1 deg/s at rest (131 LSB/(deg/s))
    rows["enc_rw"][still:] = np.arange(1, n - still + 1)  # moving from row `still`
    rows["imu_gx"][still:] = 262 + 1000
    return rows


def test_gyro_offset_from_a_still_segment():
    rb = rebuild(still_then_moving(), Params())
    note = next(n for n in rb.notes if n.startswith("gyro zero-rate offset"))
    assert "+2.000" in note and "-1.000" in note and "still segment" in note
    # rates are rebuilt as counts / 131 minus the offset: 0 at rest
    assert rb.rows["est_roll_rate"][:59] == pytest.approx(0.0, abs=1e-12)
    assert "est_roll" not in rb.rebuilt  # no accelerometer: no angle rebuilt
    assert any(n.startswith("cannot rebuild est_roll") for n in rb.notes)


def test_angles_rebuilt_by_the_twin_estimator_when_not_logged(run):
    rows = run.copy()
    for s in runlog.STATE_NAMES:
        rows[f"true_{s}"] = np.nan
        rows[f"est_{s}"] = np.nan
    rb = rebuild(rows, firmware_csv.robot_params())
    assert "twin's Estimator" in rb.rebuilt["est_roll"]
    # the same estimator as the run's own, without its calibration and warm-up: the
    # run's estimate within 1 deg after the first second (the logged-vs-true error
    # of such runs is 0.3 deg RMS; the missing level calibration adds its offset)
    err = np.abs(rb.rows["est_roll"][100:] - run["est_roll"][100:])
    assert np.max(err) < math.radians(1.0)


def test_one_late_timestamp_does_not_split_the_log(logs, tmp_path):
    from telemetry.replay import plant

    log_path, map_path = logs["right"]
    lines = log_path.read_text().splitlines()
    cells = lines[200].split(",")
    cells[0] = str(int(cells[0]) + 1)  # an 11 ms step, then a 9 ms one; seq consecutive
    lines[200] = ",".join(cells)
    late = tmp_path / "late.csv"
    late.write_text("\n".join(lines) + "\n")
    counts = []
    for path in (log_path, late):
        prep = prepare(load_log(path, columns=map_path), Params())
        starts, skipped = plant.window_starts(prep.rows, prep.params, 20, 20)
        counts.append((len(starts), skipped["gap"]))
    # expected: the same windows as the clean log (400 rows: starts 0, 20, ..., 360)
    assert counts[0] == counts[1] == (19, 0)


def test_encoder_ratio_follows_the_motor_damping_of_a_changed_robot():
    """A robot that differs from the model moves the encoder ratio, but within the bound.

    Expected: the motor-law fit is dominated by the damping term D = K_t K_e / R + B_v
    (back-EMF), so 60 % more viscous friction (B_v 0.1 -> 0.16 N m s/rad, D +9.5 %)
    raises k by about D's ratio, 1.095, and a 20 % heavier wheel hardly at all;
    tolerance 0.03 for the inertia term's share. Both stay inside the warning bound
    (the changed robot is the largest the threshold calibration must detect).
    """
    from telemetry.replay.consistency import RATIO_BOUND
    from twin.loop import simulate

    base = Params()
    changed = base.replace({"robot.rw_inertia": 1.2 * base.robot.rw_inertia,  # J_br follows
                            "motor_rw.viscous_friction": 0.16})
    ratios = []
    for robot in (base, changed):
        rows = own_schema(simulate(robot, seconds=4.0, seed=1).rows)
        prep = prepare(from_table(rows), base)
        assert prep.warnings == []
        ratios.append(prep.consistency.ratios["enc_rw/motor"])
    damping_ratio = changed.motor_rw.damping / base.motor_rw.damping
    assert ratios[1] / ratios[0] == pytest.approx(damping_ratio, abs=0.03)
    assert all(1 / RATIO_BOUND <= k <= RATIO_BOUND for k in ratios)


def test_sensor_facts_alone_apply_to_a_binary_log(tmp_path):
    # the shipped journal's robot counts the twin's 1320 per turn; a map claiming 1000
    # gives ratio 1000/1320 = 0.76, outside the bound, and the warning finds ~1320
    journal = Path(__file__).resolve().parents[2] / "examples" / "logs" / \
        "perturbed-rw-inertia.journal"
    cmap = tmp_path / "sensors.toml"
    cmap.write_text('[sensors]\n"encoders.rw_counts_per_rev" = 1000\n', encoding="utf-8")
    log = load_log(journal, columns=cmap)
    assert log.sensors["encoders.rw_counts_per_rev"] == 1000
    prep = prepare(log, Params())
    assert prep.params.encoders.rw_counts_per_rev == 1000
    assert len(prep.warnings) == 1 and "likely resolution" in prep.warnings[0]
    fits = int(prep.warnings[0].split("about ")[1].split()[0])
    assert abs(fits - 1320) < 70  # 5 %: the ratio's spread on correct logs (0.99-1.00)
