"""Replay logs against the twin: estimator parity, plant k-step prediction, closed loop.

Library entry points: :func:`load_log`, :func:`replay`, :func:`write_report`; parameter
fitting is :mod:`telemetry.fit`. See ``docs/replay.md``.

The names below load on first use (PEP 562), so that ``telemetry`` commands which do not
replay (``ports``, ``record``) start without importing SciPy.
"""

from __future__ import annotations

import importlib
from typing import Any

from telemetry.frontdoor import make_callable

_EXPORTS = {
    "ReplayError": "telemetry.replay.api",
    "replay": "telemetry.replay.api",
    "prepare": "telemetry.replay.api",
    "Prepared": "telemetry.replay.api",
    "ReplayLog": "telemetry.replay.logs",
    "from_table": "telemetry.replay.logs",
    "load_log": "telemetry.replay.logs",
    "ThresholdError": "telemetry.replay.metrics",
    "Thresholds": "telemetry.replay.metrics",
    "load_thresholds": "telemetry.replay.metrics",
    "write_report": "telemetry.replay.report",
    "MODES": "telemetry.replay.result",
    "ReplayResult": "telemetry.replay.result",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'telemetry.replay' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


make_callable(__name__)  # telemetry.replay(...) is telemetry.api.replay (telemetry/frontdoor.py)
