"""Shared helpers for the telemetry tests: deterministic run-log rows and their frames."""

from __future__ import annotations

import numpy as np
import pytest

from telemetry import synthetic, wire


def frames_for(n: int, seed: int = 0) -> tuple[np.ndarray, list[bytes]]:
    """``n`` synthetic rows and one encoded sample frame per row (seq = row index)."""
    rows = synthetic.table(n, seed)
    return rows, wire.encode_samples(rows, np.arange(n))


@pytest.fixture
def stream200() -> tuple[np.ndarray, list[bytes]]:
    return frames_for(200)
