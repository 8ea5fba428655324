"""Metrics, thresholds and the pass/fail verdict.

Every number replay computes becomes a :class:`Metric` with a dotted name, e.g.
``plant.roll.h100ms.rmse``; a threshold, when one applies, makes it gate the run.
Thresholds are matched by glob pattern on the name (:func:`fnmatch.fnmatchcase`); the
last matching entry wins, defaults first and then the user's TOML file, so a file can
tighten, loosen or disable (``false``) any default. A pattern's direction comes from the
metric: ``*.fit_pct`` and ``*.peak`` must be *at least* the threshold, everything else
*at most* (the absolute value, for signed metrics such as ``bias`` and ``lag_ms``).

TOML override format::

    [thresholds]
    "plant.roll.*.rmse" = 0.002        # rad
    "plant.*.fit_pct" = 85.0           # percent
    "align.lag_ms" = false             # report only

Default values: :data:`DEFAULT_THRESHOLDS` (documented in ``docs/replay.md``).
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.tomlfile import read_toml

DEFAULT_THRESHOLDS: dict[str, float | bool] = {
    # plant k-step prediction, fit % of the logged change over the horizon
    "plant.roll.h*.fit_pct": 95.0,
    "plant.roll_rate.h*.fit_pct": 92.0,
    "plant.pitch.h*.fit_pct": 92.0,
    "plant.pitch_rate.h*.fit_pct": 85.0,
    "plant.rw_speed.h*.fit_pct": 95.0,
    "plant.wheel_speed.h*.fit_pct": 90.0,
    # absolute errors at the longest horizon [rad, rad/s]
    "plant.roll.h200ms.rmse": 0.0015,
    "plant.pitch.h200ms.rmse": 0.0025,
    "plant.rw_speed.h200ms.rmse": 0.05,
    # command-to-motion lag beyond the modelled low-pass [ms]
    "align.lag_ms": 5.0,
    # estimator and controller parity (max |twin - log|) [rad, rad/s, duty]
    "estimator.roll.max_abs": 1e-4,
    "estimator.pitch.max_abs": 1e-4,
    "estimator.roll_rate.max_abs": 1e-3,
    "estimator.pitch_rate.max_abs": 1e-3,
    "estimator.rw_speed.max_abs": 1e-3,
    "estimator.wheel_speed.max_abs": 1e-3,
    "controller.duty_rw.max_abs": 1e-3,
    "controller.duty_wheel.max_abs": 1e-3,
    # closed loop, relative difference of twin vs log statistics
    "closed_loop.*.rel_diff": 0.25,
    "closed_loop.fall_mismatch": 0.5,  # 0 or 1: the twin falls if and only if the log does
}
"""Default thresholds by glob pattern (module docstring for the direction rule)."""

MEASURED_PLANT_THRESHOLDS: dict[str, float | bool] = {
    "plant.*": False,
    "sensors.*": False,
    "align.lag_ms": False,
    "plant.rw_balance.inertia_pct": 3.909,
}
"""Defaults for logs without a true state (field logs; the reference rebuilt from the
measurements, :func:`telemetry.replay.plant.reference_states`), calibrated by
``python -m telemetry.replay.calibrate -n 25 --reference measured``
(:mod:`telemetry.replay.calibrate`) on simulated firmware logs of robots as built,
against robots with a heavier reaction wheel and more wheel friction: the reaction
wheel's inertia from its momentum balance (:mod:`telemetry.replay.balance`) within
3.909 % of the twin's; it does not depend on the reference state, so both profiles
gate it alike. Rates in docs/replay.md."""

SMOOTHED_PLANT_THRESHOLDS: dict[str, float | bool] = {
    "plant.*": False,
    "sensors.*": False,
    "align.lag_ms": False,
    "plant.rw_balance.inertia_pct": 3.909,
}
"""Defaults for logs without a true state whose reference is the smoothed state
(:func:`telemetry.replay.reference.replay_reference`, the default when the log has raw
readings), calibrated as :data:`MEASURED_PLANT_THRESHOLDS` by
``python -m telemetry.replay.calibrate -n 25`` (its default reference): held out, 4 %
false alarms and 100 % detection (docs/replay.md)."""

MEASURED_CLOSED_LOOP_THRESHOLDS: dict[str, float | bool] = {
    "closed_loop.*.rel_diff": False,
    "closed_loop.rms_roll.rel_diff": 1.5,
    "closed_loop.rms_pitch.rel_diff": 1.5,
    "closed_loop.peak_roll.rel_diff": 1.5,
    "closed_loop.peak_pitch.rel_diff": 1.5,
    "closed_loop.envelope_rw_speed.rel_diff": 1.5,
    "closed_loop.envelope_wheel_speed.rel_diff": 1.5,
}
"""Closed-loop defaults for logs without a true state, from
``python -m telemetry.replay.calibrate_closedloop -n 25``
(:mod:`telemetry.replay.calibrate_closedloop`): the statistics do not separate changed
robots from robots as built, so only gross amplitude differences gate (a twin 2.5 times
as agitated as the log), with ``closed_loop.fall_mismatch``; rates in docs/replay.md."""

AT_LEAST_SUFFIXES = (".fit_pct", ".peak")


class ThresholdError(ValueError):
    """A threshold file that cannot be used; the message is one line."""


@dataclass(frozen=True)
class Metric:
    """One computed number, its unit, and its gate (``threshold`` None: report only)."""

    name: str
    value: float
    unit: str = ""
    threshold: float | None = None
    at_least: bool = False

    @property
    def passed(self) -> bool:
        """True without a threshold; a NaN value fails a gated metric."""
        if self.threshold is None:
            return True
        if not math.isfinite(self.value):
            return False
        if self.at_least:
            return self.value >= self.threshold
        return abs(self.value) <= self.threshold

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": self.value if math.isfinite(self.value) else None,
            "unit": self.unit,
            "threshold": self.threshold,
            "op": (">=" if self.at_least else "<=|x|") if self.threshold is not None else None,
            "passed": self.passed,
        }


def at_least(name: str) -> bool:
    """Whether a metric must be at least its threshold (fit %, correlation peaks)."""
    return name.endswith(AT_LEAST_SUFFIXES)


class Thresholds:
    """Ordered glob patterns -> threshold (or False: no gate)."""

    def __init__(self, entries: dict[str, float | bool] | None = None,
                 overrides: dict[str, float | bool] | None = None) -> None:
        self.defaults = dict(entries if entries is not None else DEFAULT_THRESHOLDS)
        self.overrides = dict(overrides or {})

    @property
    def entries(self) -> list[tuple[str, float | bool]]:
        return [*self.defaults.items(), *self.overrides.items()]

    def with_overrides(self, overrides: dict[str, float | bool]) -> Thresholds:
        return Thresholds(self.defaults, {**self.overrides, **overrides})

    def measured_profile(self) -> Thresholds:
        """The same overrides on the defaults for logs without a true state."""
        return self._profile(MEASURED_PLANT_THRESHOLDS)

    def smoothed_profile(self) -> Thresholds:
        """The same overrides on the defaults for logs scored on the smoothed state."""
        return self._profile(SMOOTHED_PLANT_THRESHOLDS)

    def _profile(self, profile: dict[str, float | bool]) -> Thresholds:
        # the profile's entries after every default (the last match wins: a gate whose
        # name is also a default key must not stay before the profile's "plant.*" off)
        # field logs, whatever the plant reference: the closed-loop profile too
        profile = {**profile, **MEASURED_CLOSED_LOOP_THRESHOLDS}
        rest = {k: v for k, v in self.defaults.items() if k not in profile}
        return Thresholds({**rest, **profile}, self.overrides)

    def lookup(self, name: str) -> float | None:
        """The threshold for a metric name, or None."""
        found: float | bool | None = None
        for pattern, value in self.entries:
            if fnmatch.fnmatchcase(name, pattern):
                found = value
        if found is None or found is False or found is True:
            return None
        return float(found)

    def metric(self, name: str, value: float, unit: str = "") -> Metric:
        """A metric gated by whatever threshold matches its name."""
        return Metric(name, float(value), unit, self.lookup(name), at_least(name))


def load_thresholds(path: str | Path | None) -> Thresholds:
    """Defaults, overridden by a TOML file's ``[thresholds]`` table if given.

    Raises
    ------
    ThresholdError
        Unreadable file, bad TOML, a missing ``[thresholds]`` table, or a value that is
        neither a finite number nor ``false``.
    """
    base = Thresholds()
    if path is None:
        return base
    path = Path(path)
    data = read_toml(path, "threshold file", ThresholdError)
    table = data.get("thresholds")
    if not isinstance(table, dict):
        raise ThresholdError(f"{path}: expected a [thresholds] table of pattern = number")
    over: dict[str, float | bool] = {}
    for key, value in table.items():
        if value is False:
            over[key] = False
        elif isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(
                value):
            over[key] = float(value)
        else:
            raise ThresholdError(f"{path}: {key}: expected a finite number or false, "
                                 f"got {value!r}")
    return base.with_overrides(over)


def error_stats(err: np.ndarray, increment: np.ndarray) -> dict[str, float]:
    """RMSE, max |error|, bias and NRMSE fit % of one channel's k-step errors.

    ``fit_pct = 100 (1 - ||e|| / ||Δ - mean Δ||)`` with Δ the logged change over the
    horizon: 100 is a perfect prediction, 0 is no better than predicting the mean change
    (the usual system-identification fit, applied to the change so that a slowly moving
    state does not make every prediction look good). NaN errors (failed windows) are
    left out.
    """
    ok = np.isfinite(err) & np.isfinite(increment)
    e, d = err[ok], increment[ok]
    if not len(e):
        return {"rmse": math.nan, "max": math.nan, "bias": math.nan, "fit_pct": math.nan}
    spread = float(np.linalg.norm(d - d.mean()))
    fit = 100.0 * (1.0 - float(np.linalg.norm(e)) / spread) if spread > 0 else math.nan
    return {
        "rmse": float(np.sqrt(np.mean(e * e))),
        "max": float(np.max(np.abs(e))),
        "bias": float(np.mean(e)),
        "fit_pct": fit,
    }
