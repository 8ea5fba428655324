"""The twin's front door: run a closed loop and get a result with methods.

::

    import twin

    run = twin.simulate()              # the paper's scenario: φ0 = −5°, ψ0 = +5°, 10 s
    print(run.summary()["fell"])       # the dictionary `twin simulate --json` prints
    run.plot("run.png")                # angles, wheel speeds, torques (docs/img/)

:func:`simulate` is a thin layer over :func:`twin.loop.simulate` (keyword arguments pass
through); ``twin simulate`` is a thin layer over it. See ``docs/python-api.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twin.params import Params, load_params
from twin.scenario import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_SECONDS = 10.0
"""Simulated time of a run whose scenario sets no duration [s] (the paper's Figs. 4–5)."""


@dataclass(frozen=True)
class SimulationResult:
    """A finished closed-loop run.

    Attributes
    ----------
    table
        The run log, one row per control step: a NumPy structured array whose named
        columns are :data:`twin.runlog.COLUMNS` (``table["true_roll"]`` [rad], ``t_us``
        [µs], …).
    fell
        Whether an angle passed ``params.run.fall_angle_deg`` (the run stops there).
    seconds, wall_seconds
        Simulated time [s] and the wall-clock time it took [s].
    params
        The parameters the run used.
    controller, sensors, seed, scenario
        How it was run (the scenario by name).
    """

    table: np.ndarray
    fell: bool
    seconds: float
    wall_seconds: float
    params: Params
    controller: str
    sensors: str
    seed: int
    scenario: str
    disturbances: tuple[float, ...] = ()
    """Start times of the scenario's impulses [s] (the disturbance settling figures)."""

    @property
    def rt_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.seconds / self.wall_seconds if self.wall_seconds > 0 else float("inf")

    def summary(self) -> dict[str, Any]:
        """The run's summary: the dictionary ``twin simulate --json`` prints.

        Keys: ``fell``, ``seconds``, ``rt_factor``, every figure of
        :data:`twin.study.runmetrics.METRICS` under the study table's name
        (``balanced``, ``settling_roll_s``, ``disturbance_settling_roll_s``,
        ``peak_roll_deg``, ``peak_torque_rw_nm``, ``saturation_rw_s``,
        ``estimator_rms_roll_deg``, …; None where the run cannot have one), then
        ``controller``, ``seed``, ``sensors``, ``scenario`` (the command adds the paths it
        wrote, ``log`` and ``plot``).
        """
        from twin.metrics import summarize

        out = summarize(self.table, fell=self.fell, seconds=self.seconds,
                        rt_factor=self.rt_factor, params=self.params,
                        disturbances=self.disturbances)
        out.update({
            "controller": self.controller,
            "seed": self.seed,
            "sensors": self.sensors,
            "scenario": self.scenario,
        })
        return out

    def to_csv(self, path: str | Path | None = None) -> Path | str:
        """The run log as CSV (``twin.runlog``'s schema): written to ``path`` and the path
        returned, or returned as text when ``path`` is None."""
        from twin import runlog

        if path is None:
            return runlog.to_csv_text(self.table)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        runlog.write_csv(self.table, path)
        return path

    @property
    def title(self) -> str:
        """The plot's title: scenario, controller, sensors, seed."""
        return f"{self.scenario}, {self.controller}, sensors {self.sensors}, seed {self.seed}"

    def plot(self, path: str | Path | None = None) -> Path | Figure:
        """Angles (estimates dashed), wheel speeds and motor torques against time.

        Saved as a PNG at ``path`` (the path returned), or, when ``path`` is None, the
        matplotlib ``Figure`` returned (it displays in a notebook). Matplotlib is
        imported here, not by ``import twin``.
        """
        from twin.plots import plot_run, run_figure

        if path is None:
            return run_figure(self.table, self.title)
        return plot_run(self.table, path, self.title)


def _controller_name(controller: str | Callable[..., Any]) -> str:
    if isinstance(controller, str):
        return controller
    return str(getattr(controller, "name", type(controller).__name__))


def simulate(params: Params | str | Path | None = None, *,
             scenario: Scenario | str | Path | None = None, seconds: float | None = None,
             seed: int = 0, controller: str | Callable[[np.ndarray], np.ndarray] = "lqr",
             sensors: str = "gy86", **options: Any) -> SimulationResult:
    """Run the twin's closed loop (the paper's scenario by default).

    Parameters
    ----------
    params
        Parameters, or the path of a TOML file overriding the defaults (Table I);
        None: the defaults.
    scenario
        Initial condition and impulses, or the path of a scenario TOML
        (``examples/scenarios/``); None: the paper's Sec. V release from φ0 = −5°,
        ψ0 = +5° (``roll0_deg``, ``pitch0_deg`` in ``options`` move it).
    seconds
        Simulated time [s]; None: the scenario's duration, else 10 s.
    seed
        Run seed: one seed reproduces a run bit for bit.
    controller
        ``"lqr"`` (the paper's DLQR, the default), ``"pid"``, ``"survey-lqr"``, or a
        callable from the 6-state estimate to the two duties.
    sensors
        ``"gy86"`` (MPU-6050 and encoder models with the Kalman estimator), ``"ideal"``
        (exact readings through the estimator) or ``"truth"`` (the controller sees the
        true state).
    **options
        Passed to :func:`twin.loop.simulate` (``roll0_deg``, ``pitch0_deg``, ``gui``,
        ``on_row``).

    Raises
    ------
    twin.params.ParameterError
        A bad parameter or scenario file, or a setting outside its range
        (:mod:`twin.limits`: ``seconds`` up to 3,600 s, the seed, the initial tilt inside
        the fall angle, impulses inside the run); one line naming the field.
    twin.simulation.SimulationError
        The simulation produced a non-finite state.
    """
    from twin.loop import simulate as run_loop

    if params is None:
        params = Params()
    elif not isinstance(params, Params):
        params = load_params(params)
    if scenario is not None and not isinstance(scenario, Scenario):
        from twin.scenario import load_scenario

        scenario = load_scenario(scenario)
    if seconds is None:
        duration = scenario.duration if scenario is not None else None
        seconds = duration if duration is not None else DEFAULT_SECONDS
    result = run_loop(params, seconds=seconds, seed=seed, controller=controller,
                      sensors=sensors, scenario=scenario, **options)
    if scenario is None:
        from twin.loop import paper_scenario

        scenario = paper_scenario()
    return SimulationResult(result.rows, result.fell, result.seconds, result.wall_seconds,
                            result.params, _controller_name(controller), sensors, seed,
                            scenario.name, scenario.disturbance_starts)
