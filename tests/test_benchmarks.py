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
    result = json.loads(out.stdout.strip().splitlines()[-1])
    for name in ("bare", "replay", "truth", "truth_warm", "gy86", "gy86_warm"):
        assert result[f"{name}_rt_factor"] > 0
    for layer in ("physics", "queries", "motor", "truth", "gy86_warm"):
        assert result[f"layer_{layer}_us_per_control_step"] > 0
    assert result["seconds"] == 0.3
