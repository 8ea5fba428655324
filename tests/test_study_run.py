"""Whole studies: the same table whatever the backend, resume, failures, the CLI contract.

Runs are 0.5 s of simulated time (about 0.1 s of wall time each) on a few points, so the
file stays well under a minute on two cores including a real Dask LocalCluster.
"""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.terminal import run_with_stderr_on_a_terminal
from twin.simulation import SimulationError
from twin.study import JournalError, make_backend, parse_spec, run_study
from twin.study.backends import InlineBackend
from twin.study.journal import JOURNAL
from twin.study.tables import read_table

SPEC = """
[study]
name = "tiny"
seconds = 0.5
seeds = 2

[[vary]]
name = "motor_rw.lpf_cutoff"
values = [10.0, 30.0]

[[vary]]
name = "robot.rim_radius"
values = [0.005, 0.01]
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "tiny.toml"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def spec(spec_file):
    from twin.study import load_spec

    return load_spec(spec_file)


@pytest.fixture(scope="module")
def reference(spec, tmp_path_factory):
    """The study run inline, in this process: the table every other way must match."""
    out = tmp_path_factory.mktemp("inline")
    result = run_study(spec, out, plots=True)
    return result, read_table(result.table)


def canonical(table: dict) -> str:
    # NaN != NaN, so compare the JSON text (NaN is written as NaN by json.dumps)
    return json.dumps(table, sort_keys=True)


def test_inline_study_writes_every_output(reference):
    result, table = reference
    assert result.runs == 8 and result.failed == 0
    assert table["run_id"] == list(range(8))
    out = result.table.parent
    for name in ("summary.csv", "timing.csv", JOURNAL, "study.json", "spec.toml"):
        assert (out / name).exists(), name
    assert {p.name for p in result.plots} == {"heatmap.png", "heatmap-rms_roll_deg.png",
                                              "sweep-motor_rw.lpf_cutoff.png"}
    assert "wall_s" not in table  # timings live in timing.csv only
    summary = read_table(result.summary)
    assert summary["n_runs"] == [2, 2, 2, 2]
    # the paper's scenario balances at every point; 2/2 gives Wilson [0.342, 1]
    assert summary["success_rate"] == [1.0] * 4
    assert summary["success_ci_low"][0] == pytest.approx(0.3424, abs=1e-4)


def test_cli_with_two_workers_gives_the_same_table(reference, spec_file, tmp_path):
    out = tmp_path / "two"
    code, stdout, stderr = run_with_stderr_on_a_terminal(
        [sys.executable, "-m", "twin", "study", str(spec_file), "--out", str(out),
         "--workers", "2", "--json", "--no-plot"])
    assert code == 0, stderr
    assert json.loads(stdout.strip()).keys() == {"runs", "failed", "seconds"}
    assert json.loads(stdout)["runs"] == 8 and json.loads(stdout)["failed"] == 0
    # On a terminal the tqdm bar goes to stderr and ends at all runs done.
    assert "study:" in stderr and "8/8" in stderr
    assert canonical(read_table(out / "runs.parquet")) == canonical(reference[1])
    # Every run names the worker process that ran it (host:pid), and no more than the
    # two asked for ran them (which of the two took how many is the pool's business).
    workers = read_table(out / "timing.csv")["worker"]
    assert len(workers) == 8 and all(re.fullmatch(r"[^:]+:\d+", w) for w in workers)
    assert 1 <= len(set(workers)) <= 2


def test_dask_local_cluster_gives_the_same_table(reference, spec, tmp_path):
    pytest.importorskip("distributed")
    result = run_study(spec, tmp_path, backend=make_backend(2, "local"), plots=False)
    assert canonical(read_table(result.table)) == canonical(reference[1])


class Recording(InlineBackend):
    def __init__(self) -> None:
        self.seen: list[int] = []

    def map(self, runs):
        for rec in super().map(runs):
            self.seen.append(rec["run_id"])
            yield rec


def test_resume_skips_finished_runs_and_survives_a_cut_line(reference, spec, tmp_path):
    out = reference[0].table.parent
    lines = (out / JOURNAL).read_text().splitlines(keepends=True)
    (tmp_path / JOURNAL).write_text("".join(lines[:3]) + lines[3][:25])  # killed mid-write
    (tmp_path / "study.json").write_text((out / "study.json").read_text())
    backend = Recording()
    result = run_study(spec, tmp_path, backend=backend, resume=True, plots=False)
    done = {json.loads(line)["run_id"] for line in lines[:3]}
    assert sorted(backend.seen) == sorted(set(range(8)) - done)
    assert result.skipped == 3 and result.ignored_lines == 1
    assert canonical(read_table(result.table)) == canonical(reference[1])
    again = Recording()
    run_study(spec, tmp_path, backend=again, resume=True, plots=False)
    assert again.seen == []


def test_an_existing_or_different_study_is_not_overwritten(reference, spec, tmp_path):
    out = reference[0].table.parent
    with pytest.raises(JournalError, match="pass --resume"):
        run_study(spec, out, plots=False)
    other = parse_spec({"study": {"seconds": 0.5},
                        "vary": [{"name": "motor_rw.lpf_cutoff", "values": [5.0]}]})
    with pytest.raises(JournalError, match="different study"):
        run_study(other, out, resume=True, plots=False)


def test_a_failing_run_is_recorded_and_the_study_goes_on(monkeypatch, tmp_path):
    import twin.loop

    real = twin.loop.simulate

    def flaky(params, **kw):
        if params.motor_rw.lpf_cutoff == 20.0:
            raise SimulationError("non-finite state at t = 0.120 s: [nan, ...]")
        if params.motor_rw.lpf_cutoff == 25.0:
            raise ZeroDivisionError("boom")
        return real(params, **kw)

    monkeypatch.setattr(twin.loop, "simulate", flaky)
    spec = parse_spec({"study": {"seconds": 0.3},
                       "vary": [{"name": "motor_rw.lpf_cutoff",
                                 "values": [10.0, 20.0, 25.0, 30.0]}]})
    result = run_study(spec, tmp_path, plots=True)
    table = read_table(result.table)
    assert result.runs == 4 and result.failed == 2
    assert table["status"] == ["ok", "failed", "failed", "ok"]
    assert table["error"][1].startswith("SimulationError: non-finite state")
    assert table["error"][2] == "ZeroDivisionError: boom"
    assert math.isnan(table["rms_roll_deg"][1]) and table["balanced"][3] == 1.0
    summary = read_table(result.summary)
    assert summary["n_failed"] == [0, 1, 1, 0]
    assert math.isnan(summary["success_rate"][1])  # no completed run: no rate


def test_cli_reports_a_bad_spec_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[vary]]\nname = "robot.rim_radiuss"\nvalues = [0.01]\n')
    proc = subprocess.run([sys.executable, "-m", "twin", "study", str(bad), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "robot.rim_radiuss: unknown parameter" in proc.stderr


RW_INERTIA_SWEEP = """
[study]
name = "rw-inertia"
seconds = 0.5
seeds = 1

[[vary]]
name = "robot.rw_inertia"
values = [0.0114512, 0.013472, 0.0154928]
"""


def test_study_sweeps_rw_inertia_by_15_percent(tmp_path):
    # J_r -15 %, Table I, +15 %: each run builds a consistent robot (J_br follows J_r by
    # half its change, twin.params.COUPLINGS); +15 % with J_br fixed would break the body's
    # triangle inequality and fail every run of that point.
    path = tmp_path / "rw.toml"
    path.write_text(RW_INERTIA_SWEEP)
    from twin.study import load_spec

    result = run_study(load_spec(path), tmp_path / "out", plots=False)
    assert result.runs == 3 and result.failed == 0
    assert read_table(result.summary)["success_rate"] == [1.0] * 3


def test_a_metric_no_run_has_is_a_panel_that_says_so(spec, reference):
    # the paper's scenario balances at every point, so no run has a time to fall
    from twin.study.plots import sweep_figure

    result, table = reference
    assert all(math.isnan(v) for v in table["time_to_fall_s"])
    fig = sweep_figure(spec, table, read_table(result.summary), "motor_rw.lpf_cutoff",
                       metrics=("rms_roll_deg", "time_to_fall_s"))
    _rate, rms, fall = fig.axes[:3]
    assert rms.axison and rms.lines and not fall.axison
    assert "no run has a value" in fall.texts[0].get_text()
