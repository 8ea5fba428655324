"""Expectations: bounds on a run's figures, read from a scenario file's ``[expect]`` table.

::

    [expect]
    seeds = 4                  # run seeds 0..3, or a list such as [0, 7, 9]; default 1
    fraction = 1.0             # share of the seeds that must meet each bound; default 1
    controller = "lqr"         # optional: lqr | pid | survey-lqr (default: twin check's)
    sensors = "gy86"           # optional: gy86 | ideal | truth (default: twin check's)
    balanced = { min = 1 }
    disturbance_settling_roll_s = { max = 2.0 }
    saturation_rw_s = { max = 0.2 }
    final_roll_deg = { value = 0.0, tol = 0.1 }
    peak_pitch_deg = { max = 2.0, fraction = 0.75 }

Every other key is a figure of :data:`twin.study.runmetrics.METRICS` (the names of
``twin simulate --json`` and of a study's table) with a bound: ``min`` and/or ``max``
(inclusive), or a target ``value`` with an absolute tolerance ``tol``
(``|measured - value| <= tol``); a bound may carry its own ``fraction``. A NaN figure (a
settling time that never came, a run that failed) meets no bound.

A bound holds when at least ``ceil(fraction × seeds)`` seeds meet it. The value it is
judged by, and the one reports and baselines show, is that seed's: the k-th best of the
seeds with k = ceil(fraction × seeds), ordered by how far each is from breaking the bound
(:meth:`Bound.excess`). With fraction 1 that is the worst seed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from twin.controllers import CONTROLLERS
from twin.params import ParameterError
from twin.study.runmetrics import METRICS
from twin.study.spec import SENSORS as SENSOR_MODES

_SETTINGS = {"seeds", "fraction", "controller", "sensors"}
_BOUND_KEYS = {"min", "max", "value", "tol", "fraction"}


class ExpectError(ParameterError):
    """An ``[expect]`` table is wrong; the message names the field (``twin check`` exits 2)."""


@dataclass(frozen=True)
class Bound:
    """A bound on one figure: ``low <= v <= high``, or ``|v - value| <= tol``."""

    metric: str
    low: float | None = None
    high: float | None = None
    value: float | None = None
    tol: float | None = None
    fraction: float = 1.0

    def excess(self, v: float) -> float:
        """How far ``v`` is beyond the bound, in the figure's unit: <= 0 holds, > 0 breaks.

        Inside the bound it is minus the distance to the nearest limit, so a larger excess
        is always a worse value; NaN is infinitely bad.
        """
        if math.isnan(v):
            return math.inf
        if self.value is not None:
            assert self.tol is not None
            return abs(v - self.value) - self.tol
        parts = []
        if self.high is not None:
            parts.append(v - self.high)
        if self.low is not None:
            parts.append(self.low - v)
        return max(parts)

    def holds(self, v: float) -> bool:
        """Whether one value meets the bound."""
        return self.excess(v) <= 0.0

    @property
    def scale(self) -> float:
        """The bound's own size [figure's unit]: the tolerance of a target, the width of a
        two-sided bound, else the magnitude of its limit (the baseline margin's unit)."""
        if self.value is not None:
            assert self.tol is not None
            return self.tol
        if self.low is not None and self.high is not None:
            return self.high - self.low
        return abs(self.high if self.high is not None else self.low)  # type: ignore[arg-type]

    def describe(self) -> str:
        """The bound as a short text, e.g. ``<= 2`` or ``in [0, 1]`` or ``= 0 ± 0.1``."""
        if self.value is not None:
            return f"= {self.value:g} ± {self.tol:g}"
        if self.low is not None and self.high is not None:
            return f"in [{self.low:g}, {self.high:g}]"
        if self.high is not None:
            return f"<= {self.high:g}"
        return f">= {self.low:g}"

    def needed(self, n_seeds: int) -> int:
        """Seeds that must meet the bound out of ``n_seeds``: ceil(fraction × n)."""
        return max(1, math.ceil(self.fraction * n_seeds - 1e-9))


@dataclass(frozen=True)
class Expectations:
    """A scenario's ``[expect]`` table: the run to make and the bounds on its figures."""

    seeds: tuple[int, ...]
    bounds: tuple[Bound, ...]
    controller: str | None = None
    sensors: str | None = None


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ExpectError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _fraction(value: Any, where: str) -> float:
    f = _number(value, where)
    if not 0.0 < f <= 1.0:
        raise ExpectError(f"{where}: expected a fraction in (0, 1], got {value!r}")
    return f


def _seeds(value: Any) -> tuple[int, ...]:
    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if is_int(value) and value >= 1:
        return tuple(range(value))
    if (isinstance(value, list) and value and all(is_int(v) and v >= 0 for v in value)
            and len(set(value)) == len(value)):
        return tuple(value)
    raise ExpectError(f"expect.seeds: expected a count >= 1 or a list of distinct "
                      f"non-negative integers, got {value!r}")


def _choice(value: Any, choices: Sequence[str], where: str) -> str:
    if value not in choices:
        raise ExpectError(f"{where}: expected one of {', '.join(choices)}, got {value!r}")
    return str(value)


def parse_bound(metric: str, table: Any, fraction: float) -> Bound:
    """One bound from its inline table; ``fraction`` is the ``[expect]`` default."""
    where = f"expect.{metric}"
    if metric not in METRICS:
        raise ExpectError(f"{where}: unknown metric (known: {', '.join(METRICS)})")
    if not isinstance(table, Mapping):
        raise ExpectError(f"{where}: expected a table such as {{ max = 2.0 }}, "
                          f"{{ min = 1 }} or {{ value = 0.0, tol = 0.1 }}, got {table!r}")
    extra = sorted(set(table) - _BOUND_KEYS)
    if extra:
        raise ExpectError(f"{where}.{extra[0]}: unknown key (known: min, max, value, tol, "
                          "fraction)")
    nums = {k: _number(table[k], f"{where}.{k}") for k in ("min", "max", "value", "tol")
            if k in table}
    frac = _fraction(table["fraction"], f"{where}.fraction") if "fraction" in table else fraction
    if "value" in nums or "tol" in nums:
        if "min" in nums or "max" in nums:
            raise ExpectError(f"{where}: give min/max or value/tol, not both")
        if "value" not in nums or "tol" not in nums:
            raise ExpectError(f"{where}: a target needs both value and tol")
        if nums["tol"] < 0:
            raise ExpectError(f"{where}.tol: must be >= 0, got {nums['tol']!r}")
        return Bound(metric, value=nums["value"], tol=nums["tol"], fraction=frac)
    if not nums:
        raise ExpectError(f"{where}: give min, max, or value and tol")
    low, high = nums.get("min"), nums.get("max")
    if low is not None and high is not None and low > high:
        raise ExpectError(f"{where}: min {low:g} is above max {high:g}")
    return Bound(metric, low=low, high=high, fraction=frac)


def parse_expect(table: Mapping[str, Any]) -> Expectations:
    """:class:`Expectations` from a scenario's ``[expect]`` table (an empty one has none).

    Raises
    ------
    ExpectError
        An unknown metric, a bound that is not a table of numbers, a bad seed count or
        fraction (one line, naming the field).
    """
    seeds = _seeds(table.get("seeds", 1))
    fraction = _fraction(table["fraction"], "expect.fraction") if "fraction" in table else 1.0
    controller = (_choice(table["controller"], CONTROLLERS, "expect.controller")
                  if "controller" in table else None)
    sensors = (_choice(table["sensors"], SENSOR_MODES, "expect.sensors")
               if "sensors" in table else None)
    bounds = tuple(parse_bound(k, v, fraction) for k, v in table.items() if k not in _SETTINGS)
    return Expectations(seeds, bounds, controller, sensors)
