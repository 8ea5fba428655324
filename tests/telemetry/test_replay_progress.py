"""Long replays show progress on stderr: a bar on a terminal, nothing on a pipe."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from tests.terminal import run_with_stderr_on_a_terminal

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "examples" / "logs" / "firmware-nominal.csv"
MAP = ROOT / "examples" / "logs" / "firmware.columns.toml"


def replay_argv(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "telemetry", "replay", str(LOG), "--columns", str(MAP),
            "--mode", "plant", "--out", str(out), *extra]


def test_plant_replay_counts_its_windows_on_a_terminal(tmp_path):
    code, _out, err = run_with_stderr_on_a_terminal(replay_argv(tmp_path / "tty"))
    assert code == 0, err
    # tqdm's bar ends "replay: 100%|...| N/N [..., .. window/s]": every window the plant
    # replay ran (the scored ones its notes count, plus any spanning the push) was counted
    assert "replay: 100%" in err and "window/s" in err
    done = re.findall(r"\| (\d+)/(\d+) \[", err)
    assert done and done[-1][0] == done[-1][1]
    scored = int(re.search(r"plant: (\d+) windows", err).group(1))
    assert int(done[-1][1]) >= scored > 0


def test_no_bar_on_a_pipe_or_with_no_progress(tmp_path):
    piped = subprocess.run(replay_argv(tmp_path / "pipe"), capture_output=True, text=True,
                           cwd=ROOT)
    assert piped.returncode == 0 and "window/s" not in piped.stderr
    code, _out, err = run_with_stderr_on_a_terminal(replay_argv(tmp_path / "off",
                                                                "--no-progress"))
    assert code == 0 and "window/s" not in err
