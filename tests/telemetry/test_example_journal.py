"""The shipped synthetic field log is what its documented command writes."""

from __future__ import annotations

from pathlib import Path

from telemetry.journal import FILE_HEADER, MAGIC
from telemetry.replay import example

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "examples" / "logs" / "perturbed-rw-inertia.journal"


def test_shipped_journal_is_what_the_command_writes(tmp_path: Path) -> None:
    # docs/replay.md ("Try it") and the module's docstring: the file was made with
    # `python -m telemetry.replay.example examples/logs/perturbed-rw-inertia.journal`,
    # the defaults (6 s, seed 7, the perturbed robot). The run and its modelled host
    # receive times are deterministic, so every record after the file header matches
    # byte for byte; the header's creation time is the host's clock when the file was made.
    out = tmp_path / "example.journal"
    assert example.main([str(out)]) == 0
    made, shipped = out.read_bytes(), SHIPPED.read_bytes()
    assert shipped[: len(MAGIC)] == made[: len(MAGIC)] == MAGIC
    assert shipped[FILE_HEADER.size :] == made[FILE_HEADER.size :]
