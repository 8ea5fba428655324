"""One study run: build its parameters, simulate, reduce the log to figures.

:func:`run_one` is what every backend calls, in a worker process or in this one. It never
raises: a run that fails (a :class:`~twin.simulation.SimulationError` such as a NaN
state, or any other exception) comes back as a record with ``status = "failed"`` and the
reason, so one bad point never stops a study.
"""

from __future__ import annotations

import inspect
import math
import os
import time
from typing import Any

from twin.params import load_params
from twin.study.runmetrics import METRICS, run_metrics
from twin.study.spec import RunSpec

CONTROLLERS: tuple[str, ...] = ("lqr",)
"""Controller names a spec may use without the twin's controller registry."""


def known_controllers() -> tuple[str, ...]:
    """The controller names :func:`twin.loop.simulate` accepts."""
    try:
        from twin import controllers  # type: ignore[attr-defined]
    except ImportError:
        return CONTROLLERS
    names = getattr(controllers, "CONTROLLERS", None) or getattr(controllers, "NAMES", None)
    return tuple(names) if names else CONTROLLERS


def check_controller(name: str) -> None:
    """Raise ValueError if ``name`` is not a controller the twin knows."""
    known = known_controllers()
    if name not in known:
        raise ValueError(f"unknown controller {name!r} (known: {', '.join(known)})")


def _controller_argument(name: str) -> Any:
    """What to pass as ``simulate(controller=...)`` for a controller name."""
    from twin.loop import simulate

    param = inspect.signature(simulate).parameters.get("controller")
    if param is not None and "str" in str(param.annotation):
        return name
    return None  # the loop's default, the paper's LQR


def failed_record(run: RunSpec, reason: str) -> dict[str, Any]:
    """The record of a run that failed with ``reason`` (figures NaN)."""
    return {"run_id": run.run_id, "key": run.key, "status": "failed",
            "error": reason.splitlines()[0][:300], **{k: math.nan for k in METRICS},
            "wall_s": math.nan, "worker": ""}


def run_one(run: RunSpec) -> dict[str, Any]:
    """Simulate one run and return its record (never raises).

    The record holds ``run_id``, ``key``, ``status`` ("ok" or "failed"), ``error`` (the
    reason, empty if ok), every :data:`~twin.study.runmetrics.METRICS` entry and, apart
    from the result proper, ``wall_s`` (wall-clock seconds) and ``worker`` (host:pid).
    """
    from twin.loop import simulate

    start = time.perf_counter()
    record: dict[str, Any] = {"run_id": run.run_id, "key": run.key, "status": "ok",
                              "error": ""}
    try:
        params = load_params(run.params_file).replace(run.overrides)
        s = run.settings
        result = simulate(params, seconds=s["seconds"], seed=run.seed,
                          roll0_deg=s["roll0_deg"], pitch0_deg=s["pitch0_deg"],
                          controller=_controller_argument(s["controller"]))
        metrics = run_metrics(result.rows, fell=result.fell, seconds=result.seconds,
                              params=params)
        record.update(metrics)
    except Exception as exc:  # a failed run is data, not a crash (module docstring)
        record.update({k: math.nan for k in METRICS})
        record["status"] = "failed"
        record["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
    record["wall_s"] = time.perf_counter() - start
    record["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return record
