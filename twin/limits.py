"""Valid ranges of a run's settings: duration, seed, initial condition and impulses.

A parameter's own range lives with its field (:mod:`twin.params`); what a run adds on top
is checked here, once, where every run starts (:func:`twin.loop.stream`,
:class:`twin.loop.ClosedLoop`), so ``twin simulate``, ``twin check``, studies and the
firmware in the loop refuse the same things with the same one-line message:

* ``seconds``: at least one control period, at most :data:`MAX_SECONDS` (the run log of a
  run is held in memory, 208 bytes per control step: an hour at 100 Hz is 75 MB);
* ``seed``: an integer in ``[0, MAX_SEED]`` (NumPy's seed sequences take no negative
  seed);
* initial roll and pitch strictly inside the fall angle (``run.fall_angle_deg``): a run
  released beyond it has fallen before it starts; initial rates within
  :data:`MAX_INITIAL_RATE`;
* impulses: starting inside the run (``0 <= t <`` the scenario's duration, or the run's
  ``seconds`` when it sets none; a run cut shorter on purpose keeps them), lasting at
  least one physics step (a shorter one is never applied), a magnitude of at most
  :data:`MAX_IMPULSE`, and a force's height on the robot (between the floor and the top
  of the reaction wheel).

Every check raises :class:`twin.params.ParameterError` (or its subclass
:class:`twin.scenario.ScenarioError`) naming the field, the value and the valid range.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

from twin.params import ParameterError, Params
from twin.scenario import MAX_DURATION, Scenario, ScenarioError

MAX_SECONDS = MAX_DURATION
"""Longest simulated run [s]: one hour, 360,000 control steps at 100 Hz."""

MAX_SEED = 2**63 - 1
"""Largest run seed (a signed 64-bit integer, which every log and table can hold)."""

MAX_INITIAL_RATE = 50.0
"""Largest initial roll or pitch rate [rad/s] (the robot falls in well under a second
from 50 rad/s; the paper releases it at rest)."""

MAX_IMPULSE = 1000.0
"""Largest impulse magnitude [N or N m]: over 100 times the largest push the default
robot rejects (README, ``twin check --max-push``)."""


def finite_number(value: Any, what: str) -> float:
    """``value`` as a float, or a :class:`ParameterError` naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(f"{what}: expected a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"{what}: must be a finite number, got {number!r}")
    return number


def check_seconds(seconds: Any, params: Params, what: str = "seconds") -> float:
    """The simulated time [s] of a run, checked against
    ``[control period, MAX_SECONDS]``."""
    value = finite_number(seconds, what)
    dt = params.timing.control_dt
    if not dt <= value <= MAX_SECONDS:
        raise ParameterError(f"{what}: must be in [{dt:g}, {MAX_SECONDS:g}] s (one control "
                             f"period to the longest run), got {value!r}")
    return value


def check_seed(seed: Any, what: str = "seed") -> int:
    """A run seed, checked to be an integer in ``[0, MAX_SEED]``."""
    if isinstance(seed, bool) or not isinstance(seed, Integral):
        raise ParameterError(f"{what}: expected an integer, got {seed!r}")
    if not 0 <= seed <= MAX_SEED:
        raise ParameterError(f"{what}: must be in [0, 2^63 - 1], got {seed}")
    return int(seed)


def check_angle(value_deg: Any, params: Params, what: str) -> float:
    """An initial tilt [deg], checked to lie strictly inside the fall angle."""
    value = finite_number(value_deg, what)
    limit = params.run.fall_angle_deg
    if not abs(value) < limit:
        raise ParameterError(f"{what}: must be within (-{limit:g}, {limit:g}) deg (inside "
                             f"the fall angle run.fall_angle_deg), got {value!r}")
    return value


def check_scenario(scenario: Scenario, params: Params, seconds: float | None = None) -> None:
    """Check a scenario against the parameters (and the run's length, when known).

    Raises
    ------
    ScenarioError
        An initial condition outside its range, or an impulse that would never act or
        acts off the robot; the message names the field.
    """
    try:
        init = scenario.initial
        check_angle(math.degrees(init.roll), params, "initial.roll_deg")
        check_angle(math.degrees(init.pitch), params, "initial.pitch_deg")
        for name in ("roll_rate", "pitch_rate"):
            rate = finite_number(getattr(init, name), f"initial.{name}")
            if abs(rate) > MAX_INITIAL_RATE:
                raise ParameterError(f"initial.{name}: must be within ±{MAX_INITIAL_RATE:g} "
                                     f"rad/s, got {rate!r}")
        step = params.timing.physics_dt
        robot = params.robot
        top = robot.rw_height + robot.reaction_wheel_radius
        # A scenario's own duration bounds its impulses; a run cut shorter on purpose
        # (``seconds`` below the duration) keeps them.
        length = scenario.duration if scenario.duration is not None else seconds
        for n, imp in enumerate(scenario.impulses):
            where = f"impulse[{n}]"
            if imp.t < 0 or (length is not None and imp.t >= length):
                end = "the run's end" if length is None else f"{length:g}"
                raise ParameterError(f"{where}.t: must be in [0, {end}) s (inside the run), "
                                     f"got {imp.t!r}")
            if imp.duration < step:
                raise ParameterError(f"{where}.duration: must be >= {step:g} s (one physics "
                                     f"step; a shorter impulse is never applied), got "
                                     f"{imp.duration!r}")
            if abs(imp.magnitude) > MAX_IMPULSE:
                raise ParameterError(f"{where}.magnitude: must be within ±{MAX_IMPULSE:g} "
                                     f"N (or N m), got {imp.magnitude!r}")
            if imp.height is not None and not -robot.wheel_radius <= imp.height <= top:
                raise ParameterError(
                    f"{where}.height: must be in [{-robot.wheel_radius:g}, {top:g}] m (from "
                    f"the floor to the top of the reaction wheel, above the axle), got "
                    f"{imp.height!r}")
    except ScenarioError:
        raise
    except ParameterError as exc:
        raise ScenarioError(f"{scenario.name}: {exc}") from None
