"""One study run: build its parameters, simulate, reduce the log to figures.

Runs use the closed loop (:func:`twin.loop.simulate`): sensors, Kalman
estimator and actuator non-idealities, seeded by the run seed.

:func:`run_one` is what every backend calls, in a worker process or in this one. It never
raises: a run that fails (a :class:`~twin.simulation.SimulationError` such as a NaN
state, or any other exception) comes back as a record with ``status = "failed"`` and the
reason, so one bad point never stops a study. Runs in one process share its built
PyBullet worlds (:func:`worker_worlds`).
"""

from __future__ import annotations

import functools
import math
import os
import time
from typing import TYPE_CHECKING, Any

from twin.params import load_params
from twin.scenario import Initial, Scenario, load_scenario
from twin.study.gains import GAINS, controller_options
from twin.study.runmetrics import METRICS, run_metrics
from twin.study.spec import RunSpec

if TYPE_CHECKING:
    from twin.simulation import SimulationPool


def known_controllers() -> tuple[str, ...]:
    """The controller names the loop accepts (:data:`twin.controllers.CONTROLLERS`)."""
    from twin.controllers import CONTROLLERS

    return CONTROLLERS


def check_controller(name: str) -> None:
    """Raise ValueError if ``name`` is not a controller the twin knows."""
    known = known_controllers()
    if name not in known:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(known)})")


def _scenario(settings: dict[str, Any]) -> Scenario:
    """The run's scenario: the spec's file, or a tilt from roll0_deg and pitch0_deg.

    A ``impulse_magnitude`` setting replaces the magnitude of every impulse of the file
    (the push search of :mod:`twin.check.maxpush`).
    """
    if settings.get("scenario"):
        scenario = load_scenario(settings["scenario"])
        magnitude = settings.get("impulse_magnitude")
        return scenario if magnitude is None else scenario.with_magnitude(magnitude)
    return Scenario(name="initial-tilt", initial=Initial(
        roll=math.radians(settings["roll0_deg"]), pitch=math.radians(settings["pitch0_deg"])))


def failed_record(run: RunSpec, reason: str) -> dict[str, Any]:
    """The record of a run that failed with ``reason`` (figures NaN)."""
    return {"run_id": run.run_id, "key": run.key, "status": "failed",
            "error": reason.splitlines()[0][:300], **{k: math.nan for k in METRICS},
            "wall_s": math.nan, "worker": ""}


@functools.cache
def worker_worlds() -> SimulationPool:
    """This process's built PyBullet worlds, lent to one study run after another.

    A per-process cache: building a world costs about as much as simulating 1–2 s, and a
    run logs the same bytes on a lent world as on a new one (``tests/test_loop_sensors.py``).
    ``worker_worlds().close()`` closes the worlds; ``worker_worlds.cache_clear()`` then
    forgets the pool.
    """
    from twin.simulation import SimulationPool

    return SimulationPool()


def run_one(run: RunSpec) -> dict[str, Any]:
    """Simulate one run and return its record (never raises).

    The record holds ``run_id``, ``key``, ``status`` ("ok" or "failed"), ``error`` (the
    reason, empty if ok), every :data:`~twin.study.runmetrics.METRICS` entry and, apart
    from the result proper, ``wall_s`` (wall-clock seconds) and ``worker`` (host:pid).
    """
    from twin import loop
    from twin.controllers import make_controller

    start = time.perf_counter()
    record: dict[str, Any] = {"run_id": run.run_id, "key": run.key, "status": "ok",
                              "error": ""}
    try:
        params = load_params(run.params_file).replace(run.overrides)
        s = run.settings
        gains = {k: v for k, v in s.items() if k in GAINS}
        scenario = _scenario(s)
        controller = make_controller(s["controller"], params, **controller_options(gains))
        result = loop.simulate(params, seconds=s["seconds"], seed=run.seed,
                               controller=controller, sensors=s["sensors"], scenario=scenario,
                               pool=worker_worlds())
        metrics = run_metrics(result.rows, fell=result.fell, seconds=result.seconds,
                              params=params, disturbances=scenario.disturbance_starts)
        record.update(metrics)
    except Exception as exc:  # a failed run is data, not a crash (module docstring)
        record.update({k: math.nan for k in METRICS})
        record["status"] = "failed"
        record["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
    record["wall_s"] = time.perf_counter() - start
    record["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return record
