"""Scenarios: initial conditions and disturbance impulses, read from TOML.

A scenario file (examples in ``examples/scenarios/``)::

    name = "paper-fig7"
    description = "Diagonal push of Fig. 7"
    duration = 6.0                  # s, optional; replaces the CLI's --seconds

    [initial]                       # all optional, default 0
    roll_deg = -5.0
    pitch_deg = 5.0
    roll_rate = 0.0                 # rad/s
    pitch_rate = 0.0                # rad/s

    [[impulse]]
    kind = "force"                  # "force" [N] or "torque" [N m]
    t = 2.0                         # start [s]
    duration = 0.05                 # [s]
    magnitude = 10.0                # [N] or [N m]
    direction = [1.0, 1.0, 0.0]     # world frame, normalized here
    height = 0.337                  # force only: application height above the axle
                                    # on the body's centreline [m] (default: body CM)

    [expect]                        # optional: bounds for `twin check` (twin.check.expect)
    disturbance_settling_roll_s = { max = 2.0 }

Impulses are applied to the body link by the simulation, in the world frame, during
``t <= time < t + duration`` (whole physics steps). Bad files raise :class:`ScenarioError`
with one line naming the problem.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.params import ParameterError
from twin.tomlfile import read_toml


class ScenarioError(ParameterError):
    """A scenario file is wrong; the message names the key (the CLI exits 2)."""


@dataclass(frozen=True)
class Impulse:
    """A force [N] or torque [N m] on the body, constant over [t, t + duration) [s]."""

    kind: str
    t: float
    duration: float
    magnitude: float
    direction: tuple[float, float, float]
    height: float | None = None

    def active(self, time: float) -> bool:
        """True while the impulse acts at ``time`` [s]."""
        return self.t <= time < self.t + self.duration

    @property
    def vector(self) -> np.ndarray:
        """Force or torque vector in the world frame, (3,)."""
        d = np.asarray(self.direction, float)
        return self.magnitude * d / np.linalg.norm(d)

    @property
    def momentum(self) -> float:
        """Magnitude times duration [N s or N m s]."""
        return self.magnitude * self.duration


@dataclass(frozen=True)
class Initial:
    """Initial tilt [rad] and tilt rates [rad/s]."""

    roll: float = 0.0
    pitch: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """Initial condition plus impulses."""

    name: str = "default"
    description: str = ""
    duration: float | None = None
    initial: Initial = field(default_factory=Initial)
    impulses: tuple[Impulse, ...] = ()
    expect: dict[str, Any] = field(default_factory=dict, compare=False)
    """The file's ``[expect]`` table as read; :mod:`twin.check.expect` validates it."""

    @property
    def disturbance_starts(self) -> tuple[float, ...]:
        """Start times of the impulses [s], in time order."""
        return tuple(sorted(i.t for i in self.impulses))

    def with_magnitude(self, magnitude: float) -> Scenario:
        """A copy with every impulse's magnitude [N or N m] set to ``magnitude``."""
        return dataclasses.replace(self, impulses=tuple(
            dataclasses.replace(i, magnitude=float(magnitude)) for i in self.impulses))

    def active(self, time: float) -> list[Impulse]:
        """Impulses acting at ``time``."""
        return [i for i in self.impulses if i.active(time)]

    def initial_state(self) -> np.ndarray:
        """The initial state in the paper's order ``[θ̇r, φ, φ̇, θ̇w, ψ, ψ̇]``."""
        return np.array([0.0, self.initial.roll, self.initial.roll_rate, 0.0,
                         self.initial.pitch, self.initial.pitch_rate])


_LARGEST = 1e6
"""No scenario number is larger (an integer of 1e30 would overflow later); the physical
ranges, which depend on the parameters, are checked by :func:`twin.limits.check_scenario`."""

MAX_DURATION = 3600.0
"""Longest scenario duration [s] (:data:`twin.limits.MAX_SECONDS`)."""

_TOP = {"name", "description", "duration", "initial", "impulse", "expect"}
_INITIAL = {"roll_deg", "pitch_deg", "roll_rate", "pitch_rate"}
_IMPULSE = {"kind", "t", "duration", "magnitude", "direction", "height"}


def _number(table: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    value = table.get(key, default)
    if value is None:
        raise ScenarioError(f"{where}.{key}: missing")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{where}.{key}: expected a finite number, got {value!r}")
    if not -_LARGEST <= value <= _LARGEST:
        raise ScenarioError(f"{where}.{key}: must be within ±{_LARGEST:g}, got {value!r}")
    return float(value)


def _unknown(table: dict[str, Any], known: set[str], where: str) -> None:
    extra = sorted(set(table) - known)
    if extra:
        raise ScenarioError(f"{where}: unknown key {extra[0]!r}")


def parse_scenario(data: dict[str, Any]) -> Scenario:
    """A :class:`Scenario` from a parsed TOML table."""
    _unknown(data, _TOP, "scenario")
    init = data.get("initial", {})
    if not isinstance(init, dict):
        raise ScenarioError("initial: expected a table")
    _unknown(init, _INITIAL, "initial")
    initial = Initial(
        roll=math.radians(_number(init, "roll_deg", "initial", 0.0)),
        pitch=math.radians(_number(init, "pitch_deg", "initial", 0.0)),
        roll_rate=_number(init, "roll_rate", "initial", 0.0),
        pitch_rate=_number(init, "pitch_rate", "initial", 0.0),
    )
    listed = data.get("impulse", [])
    if not isinstance(listed, list):
        raise ScenarioError(f"impulse: expected a list of tables ([[impulse]]), got {listed!r}")
    impulses = []
    for n, imp in enumerate(listed):
        where = f"impulse[{n}]"
        if not isinstance(imp, dict):
            raise ScenarioError(f"{where}: expected a table")
        _unknown(imp, _IMPULSE, where)
        kind = imp.get("kind", "force")
        if kind not in ("force", "torque"):
            raise ScenarioError(f"{where}.kind: expected 'force' or 'torque', got {kind!r}")
        direction = imp.get("direction")
        if (not isinstance(direction, list) or len(direction) != 3
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in direction)
                or not 0.0 < math.hypot(*direction) < math.inf):
            raise ScenarioError(f"{where}.direction: expected three numbers, not all zero")
        duration = _number(imp, "duration", where)
        if duration <= 0:
            raise ScenarioError(f"{where}.duration: must be > 0 s")
        height = imp.get("height")
        impulses.append(Impulse(
            kind=kind, t=_number(imp, "t", where), duration=duration,
            magnitude=_number(imp, "magnitude", where),
            direction=(float(direction[0]), float(direction[1]), float(direction[2])),
            height=None if height is None else _number(imp, "height", where),
        ))
    expect = data.get("expect", {})
    if not isinstance(expect, dict):
        raise ScenarioError("expect: expected a table")
    duration = data.get("duration")
    if duration is not None:
        duration = _number(data, "duration", "scenario")
        if not 0 < duration <= MAX_DURATION:
            raise ScenarioError(f"scenario.duration: must be in (0, {MAX_DURATION:g}] s, "
                                f"got {duration!r}")
    for key in ("name", "description"):
        if not isinstance(data.get(key, ""), str):
            raise ScenarioError(f"scenario.{key}: expected a string, got {data[key]!r}")
    return Scenario(
        name=str(data.get("name", "scenario")),
        description=str(data.get("description", "")),
        duration=duration,
        initial=initial,
        impulses=tuple(impulses),
        expect=expect,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario TOML file.

    Raises
    ------
    ScenarioError
        Missing, unreadable or invalid file.
    """
    path = Path(path)
    data = read_toml(path, "scenario", ScenarioError)
    try:
        return parse_scenario(data)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
