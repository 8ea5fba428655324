"""MCAP and PlotJuggler export: every row and field read back equals the run log."""

from __future__ import annotations

import csv
import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from telemetry.export import (
    GROUPS,
    ExportError,
    attitude_quaternion,
    export_log,
    output_format,
    write_mcap,
    write_plotjuggler,
)
from twin import runlog

mcap_reader = pytest.importorskip("mcap.reader")

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "logs" / "perturbed-rw-inertia.journal"


def table(n: int = 50, seed: int = 3) -> np.ndarray:
    """A run-log table with every column filled from a seeded generator, one NaN in a
    float column, and the true state all NaN (as in a field log)."""
    rng = np.random.default_rng(seed)
    rows = runlog.empty(n)
    for c in runlog.COLUMNS:
        if c.dtype.startswith("i"):
            rows[c.name] = rng.integers(-30000, 30000, n)
        else:
            rows[c.name] = rng.normal(size=n)
    rows["t_us"] = np.arange(n) * 10_000 + 123
    for s in runlog.STATE_NAMES:
        rows[f"true_{s}"] = np.nan
    rows["duty_rw"][n // 2] = np.nan
    return rows


def read_mcap(path: Path) -> dict[str, list[tuple[int, dict]]]:
    out: dict[str, list[tuple[int, dict]]] = {}
    with path.open("rb") as fh:
        for _schema, channel, message in mcap_reader.make_reader(fh).iter_messages():
            out.setdefault(channel.topic, []).append((message.log_time,
                                                      json.loads(message.data)))
    return out


def test_every_column_but_time_is_in_exactly_one_group():
    # The groups are built from the schema's names; a column added to the run log must
    # land in a channel, not silently vanish from the export.
    grouped = [n for names in GROUPS.values() for n in names]
    assert sorted(grouped) == sorted(n for n in runlog.COLUMN_NAMES if n != "t_us")


def test_mcap_round_trip_every_row_and_field(tmp_path):
    rows = table()
    stats = write_mcap(rows, tmp_path / "log.mcap", metadata={"header": {"firmware": "x"}})
    got = read_mcap(tmp_path / "log.mcap")
    assert "/tilt" in got and "/tf" in got
    assert all(not n.startswith("true_") for n in stats.fields["/tilt"])  # all-NaN: out
    for group, names in GROUPS.items():
        present = [n for n in names if not n.startswith("true_")]
        messages = got[f"/{group}"]
        assert len(messages) == len(rows)
        for i, (log_time, msg) in enumerate(messages):
            assert log_time == int(rows["t_us"][i]) * 1000  # ns
            assert msg["t_us"] == int(rows["t_us"][i])
            for name in present:
                value = rows[name][i]
                if isinstance(value, np.floating) and not math.isfinite(value):
                    assert name not in msg  # JSON has no NaN: the field is left out
                else:
                    assert msg[name] == value.item()  # exact: JSON floats round-trip


def test_mcap_attitude_is_the_estimate_as_a_quaternion(tmp_path):
    rows = table(5)
    write_mcap(rows, tmp_path / "log.mcap")
    tf = read_mcap(tmp_path / "log.mcap")["/tf"]
    for i, (_t, msg) in enumerate(tf):
        q = msg["rotation"]
        assert (q["x"], q["y"], q["z"], q["w"]) == attitude_quaternion(
            float(rows["est_roll"][i]), float(rows["est_pitch"][i]))
        assert msg["parent_frame_id"] == "world" and msg["child_frame_id"] == "body"


def test_attitude_quaternion_matches_the_rotation_matrix():
    # Closed form: the quaternion's rotation matrix equals Rx(roll) Ry(pitch).
    roll, pitch = 0.3, -0.2
    x, y, z, w = attitude_quaternion(roll, pitch)
    r_q = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    np.testing.assert_allclose(r_q, rx @ ry, atol=1e-15)


def test_mcap_metadata_and_replay_channel(tmp_path):
    rows = table(10)
    aligned = {"t_us": rows["t_us"], "real.roll": rows["est_roll"],
               "twin.roll": rows["est_roll"] + 1.0}
    write_mcap(rows, tmp_path / "log.mcap", metadata={"header": {"gains": [[1, 2]]}},
               aligned=aligned)
    got = read_mcap(tmp_path / "log.mcap")
    assert [m["twin.roll"] for _t, m in got["/replay"]] == (rows["est_roll"] + 1.0).tolist()
    with (tmp_path / "log.mcap").open("rb") as fh:
        meta = {m.name: m.metadata for m in mcap_reader.make_reader(fh).iter_metadata()}
    assert json.loads(meta["header"]["gains"]) == [[1, 2]]
    assert json.loads(meta["export"]["rows"]) == 10


def test_plotjuggler_csv_time_first_every_value(tmp_path):
    rows = table(20)
    write_plotjuggler(rows, tmp_path / "pj.csv")
    with (tmp_path / "pj.csv").open(newline="") as fh:
        records = list(csv.reader(fh))
    header, data = records[0], records[1:]
    assert header[0] == "time_s" and "true_roll" not in header
    times = [float(r[0]) for r in data]
    assert times[0] == 0.0 and all(b > a for a, b in itertools.pairwise(times))
    for i, rec in enumerate(data):
        for name, text in zip(header[1:], rec[1:], strict=True):
            value = rows[name][i]
            if isinstance(value, np.floating) and not math.isfinite(value):
                assert text == ""
            else:
                assert type(value.item())(text) == value.item()


def test_empty_log_and_unknown_format_are_refused(tmp_path):
    with pytest.raises(ExportError, match="no rows"):
        write_mcap(runlog.empty(0), tmp_path / "x.mcap")
    with pytest.raises(ExportError, match="format"):
        export_log(EXAMPLE, tmp_path / "x.mcap", "rosbag")


def test_the_format_follows_the_extension_and_a_contradiction_is_refused(tmp_path):
    assert output_format(tmp_path / "a.mcap", None) == "mcap"
    assert output_format(tmp_path / "a.CSV", None) == "plotjuggler"
    assert output_format(tmp_path / "a.json", "mcap") == "mcap"  # named: any extension
    with pytest.raises(ExportError, match="cannot tell the format"):
        output_format(tmp_path / "a.txt", None)
    with pytest.raises(ExportError, match="not plotjuggler"):
        output_format(tmp_path / "a.mcap", "plotjuggler")
    with pytest.raises(ExportError, match="not mcap"):
        output_format(tmp_path / "a.csv", "mcap")
    stats = export_log(EXAMPLE, tmp_path / "pj.csv")
    with (tmp_path / "pj.csv").open() as fh:
        assert next(csv.reader(fh))[0] == "time_s"  # PlotJuggler's CSV, not MCAP bytes
    assert stats.rows == 600
    proc = subprocess.run([sys.executable, "-m", "telemetry", "export", str(EXAMPLE),
                           "-o", str(tmp_path / "x.txt")], capture_output=True, text=True,
                          cwd=ROOT)
    assert proc.returncode == 2 and "--format" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.txt").exists()


def test_cli_exports_the_shipped_journal(tmp_path):
    out = tmp_path / "log.mcap"
    proc = subprocess.run([sys.executable, "-m", "telemetry", "export", str(EXAMPLE),
                           "-o", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    got = read_mcap(out)
    assert len(got["/imu_raw"]) == 600  # the journal's sample frames (telemetry info)
    missing = subprocess.run([sys.executable, "-m", "telemetry", "export",
                              str(tmp_path / "nope.journal"), "-o", str(out)],
                             capture_output=True, text=True, cwd=ROOT)
    assert missing.returncode == 2
    assert len(missing.stderr.strip().splitlines()) == 1
