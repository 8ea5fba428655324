"""Replay logs against the twin: estimator parity, plant k-step prediction, closed loop.

Library entry points: :func:`load_log`, :func:`replay`, :func:`write_report`; parameter
fitting is :mod:`telemetry.fit`. See ``docs/replay.md``.
"""

from telemetry.replay.api import ReplayError, replay
from telemetry.replay.logs import ReplayLog, from_table, load_log
from telemetry.replay.metrics import ThresholdError, Thresholds, load_thresholds
from telemetry.replay.report import write_report
from telemetry.replay.result import MODES, ReplayResult

__all__ = [
    "MODES",
    "ReplayError",
    "ReplayLog",
    "ReplayResult",
    "ThresholdError",
    "Thresholds",
    "from_table",
    "load_log",
    "load_thresholds",
    "replay",
    "write_report",
]
