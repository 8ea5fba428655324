"""The closed-loop benchmark runs end to end, and its baselines really are the same work.

Timings are not asserted (the machines are shared and noisy; see benchmarks/). What is:
the script runs, prints its JSON, and the torque replay, the queries-only floor and the
motor-model replay each reproduced the recorded run's final state exactly (the script
raises otherwise).
"""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_bench_closed_loop_runs_and_its_replays_reproduce_the_run():
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_closed_loop.py"),
         "--seconds", "0.3", "--repeat", "1"],
        capture_output=True, text=True, timeout=300, check=True, cwd=ROOT,
    )
    # The exit status is the check (check=True): the script raises when a replay does not
    # reproduce the recorded run. Below: the figures docs/sensors-and-control.md quotes
    # are all there under these names (a renamed or missing one would leave the docs
    # quoting nothing), and the options reached the script.
    result = json.loads(out.stdout.strip().splitlines()[-1])
    quoted = ({f"{name}_rt_factor" for name in
               ("bare", "replay", "truth", "truth_warm", "gy86", "gy86_warm")}
              | {f"layer_{layer}_us_per_control_step" for layer in
                 ("physics", "queries", "motor", "truth", "gy86_warm")})
    assert quoted <= set(result)
    assert all(isinstance(result[k], float) for k in quoted)
    assert result["seconds"] == 0.3


def test_bench_hil_runs_the_firmware_and_simulate():
    # the script raises if the firmware run faulted or fell; timings are not asserted
    import shutil

    import pytest

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_hil.py"),
         "--seconds", "0.3", "--repeat", "1", "--json"],
        capture_output=True, text=True, timeout=300, check=True, cwd=ROOT,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["frames"] == 330  # 300 start-up frames + 30 run frames, all answered
    assert result["hil_rt_factor"] > 0 and result["simulate_rt_factor"] > 0


def test_bench_env_runs_and_its_episodes_are_simulates_runs():
    # the script raises if an episode's log is not the bytes of simulate's run with the
    # same run seed (the two sides would not be the same work); timings are not asserted
    import pytest

    pytest.importorskip("gymnasium")
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_env.py"),
         "--episodes", "1", "--seconds", "0.3", "--repeat", "1"],
        capture_output=True, text=True, timeout=300, check=True, cwd=ROOT,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["control_steps"] == 30
    assert result["env_over_simulate"] > 0


def test_bench_fit_runs_and_reports_its_figures():
    # a 4 s log, 6 windows: the script's path, not its timing (timings are not asserted)
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_fit.py"), "--seconds", "4",
         "--windows", "6", "--json"],
        capture_output=True, text=True, timeout=300, check=True, cwd=ROOT,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["log_seconds"] == 4.0
    # one row per method, the default method first (the ratios are to its CPU time)
    assert list(result["methods"]) == ["auto", "prediction"]
    for method, row in result["methods"].items():
        assert {"wall_s", "cpu_s", "log_s_per_cpu_s", "evaluations",
                "cpu_ratio_to_first"} <= set(row)
        # at most the 6 asked for (the fit leaves out windows a push spoils)
        assert 3 <= row["windows"] <= 6
        # auto: the reaction wheel's two from the momentum balance (docs/fitting.md)
        assert row["by"]["robot.rw_inertia"] == ("balance" if method == "auto"
                                                 else "prediction")
    assert result["methods"]["auto"]["cpu_ratio_to_first"] == 1.0
