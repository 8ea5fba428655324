"""What a replay returns: metrics, verdict, alignment, the aligned table, notes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from telemetry.replay.align import Drift, Lag
from telemetry.replay.metrics import Metric

MODES: tuple[str, ...] = ("estimator", "plant", "closed-loop")


@dataclass
class ReplayResult:
    """The outcome of one replay.

    Attributes
    ----------
    mode
        One of :data:`MODES`.
    metrics
        Every metric, gated or not.
    lag, drift
        Time alignment of the log against the twin.
    table
        The aligned table: ``t_s`` (the common time base: MCU time since the first row,
        drift-corrected to host seconds), ``t_us``, then ``real.*`` and ``twin.*``
        columns, one row per log row.
    notes
        Human-readable facts about the run (what was skipped and why).
    extra
        Mode-specific data for the report's plots.
    """

    mode: str
    metrics: list[Metric]
    lag: Lag
    drift: Drift
    table: dict[str, np.ndarray]
    notes: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    log_info: dict[str, Any] = field(default_factory=dict)
    events: dict[str, Any] = field(default_factory=lambda: {"fell_at_s": None,
                                                           "disturbances_s": []})
    """``fell_at_s`` (float or None), ``fall_axis``, ``disturbances_s`` (list of s), on
    the table's ``t_s`` time base, ``peak_scores`` (per disturbance) and
    ``quiet_peak_score`` (:class:`telemetry.replay.events.Events`)."""

    @property
    def passed(self) -> bool:
        """True when every gated metric passes."""
        return all(m.passed for m in self.metrics)

    @property
    def failed(self) -> list[Metric]:
        return [m for m in self.metrics if not m.passed]

    def metric(self, name: str) -> Metric:
        """A metric by name (KeyError if absent)."""
        for m in self.metrics:
            if m.name == name:
                return m
        raise KeyError(name)

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` contract: mode, passed, lag_ms, metrics, notes, ``columns``
        (``{"used": [...], "rebuilt": [...]}``), consistency ``warnings``, plant mode's
        ``rw_balance`` (:func:`telemetry.replay.balance.to_json`, or ``{"reason": ...}``
        when the balance could not run; None in the other modes), and more."""
        lag_ms = self.lag.lag_ms
        return {
            "mode": self.mode,
            "passed": self.passed,
            "lag_ms": lag_ms if math.isfinite(lag_ms) else None,
            "drift_ppm": self.drift.ppm if math.isfinite(self.drift.ppm) else None,
            "failed": [m.name for m in self.failed],
            "metrics": [m.to_json() for m in self.metrics],
            "notes": self.notes,
            "columns": self.log_info.get("columns", {"used": [], "rebuilt": []}),
            "warnings": list(self.extra.get("warnings", [])),
            "events": self.events,
            "rw_balance": self.extra.get("rw_balance"),
            "log": self.log_info,
        }
