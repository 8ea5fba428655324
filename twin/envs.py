"""The twin as a Gymnasium environment: ``UnicycleTwin-v0``.

Importing this module registers ``UnicycleTwin-v0``; ``gymnasium.make`` also imports it
when the id names it, ``gymnasium.make("twin.envs:UnicycleTwin-v0")``. It needs the
``gym`` extra (``pip install ".[gym]"``). An episode is a run of ``twin simulate``: the
same :class:`twin.loop.ClosedLoop` (physics at 1 kHz, the motor model
:class:`twin.motor.Actuator`, the actuator non-idealities and the sensor models of the
parameters, the level calibration and warm-up of the estimator) with the agent in the
controller's place, at the control rate (100 Hz). Per control period t_k::

    observation_k  (from ClosedLoop.sense() at t_k)  ->  agent  ->  action_k
    -> ClosedLoop.actuate(action_k): the duties held over [t_k, t_k + Ts), 10 physics steps
    -> observation_{k+1}, reward, terminated (sensed at t_{k+1})

so an agent acting as the LQR controller makes exactly the run ``twin simulate`` makes
(``tests/test_envs.py``). Details (observations, reward, seeding, randomization):
docs/gym.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from twin import runlog
from twin.loop import ClosedLoop, paper_scenario
from twin.params import ParameterError, Params
from twin.scenario import Scenario
from twin.simulation import SimulationPool
from twin.study.spec import SpecError, draw_random

ENV_ID = "UnicycleTwin-v0"
EPISODE_SECONDS = 10.0
"""The time limit of a registered episode [s] (the length of ``twin simulate``'s run)."""
OBSERVATIONS: tuple[str, ...] = ("estimate", "sensors", "truth")
"""Observation modes: the estimator's state, the raw readings, the true state."""
INITIAL_SETTINGS: tuple[str, ...] = ("roll0_deg", "pitch0_deg")
"""Names besides the parameters' dotted names that randomization may draw: the release
tilt [deg] (the study spec's run settings of the same names)."""
TILT_WEIGHT = 1.0
"""Reward weight of the squared tilt, as a fraction of the fall angle."""
DUTY_WEIGHT = 0.01
"""Reward weight of the squared duties."""
_INT16 = (-(1 << 15), (1 << 15) - 1)
_INT64 = np.iinfo(np.int64)


def _env_sets_the_duties(_x: np.ndarray) -> np.ndarray:
    raise RuntimeError("the environment sets the duties (ClosedLoop.actuate)")


class UnicycleTwinEnv(gymnasium.Env[Any, np.ndarray]):
    """The reaction-wheel unicycle twin (module docstring; docs/gym.md).

    Parameters
    ----------
    observation
        ``"estimate"`` (default): the estimator's state (6,) ``[θ̇r, φ, φ̇, θ̇w, ψ, ψ̇]``
        [rad, rad/s], what the firmware's controller sees; ``"sensors"``: the raw readings,
        a dict of ``imu`` (6,) int32 counts (ax, ay, az, gx, gy, gz) and ``encoders`` (2,)
        int64 counts (reaction wheel, travel wheel); ``"truth"``: the true state (6,).
    params
        The twin's parameters (default: Table I and the sensor defaults).
    sensors
        ``"gy86"`` (default), ``"ideal"`` or ``"truth"`` as in ``twin simulate``;
        ``"truth"`` runs no sensors and allows only ``observation="truth"``.
    scenario
        Initial condition and pushes (default: the paper's −5°/+5° release).
    randomize
        Domain randomization: ``{dotted name: {low, high, dist}}`` with the study spec's
        random ranges (``dist`` ``"uniform"`` or ``"loguniform"``), redrawn at every
        reset; a name is a float parameter (``"robot.body_mass"``) or ``"roll0_deg"``,
        ``"pitch0_deg"`` (the release tilt).
    render_mode
        None or ``"rgb_array"``: a (height, width, 3) uint8 image of the robot, headless
        (PyBullet's TinyRenderer, the camera of ``twin simulate --video``).
    width, height
        Size of a rendered image [px].
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, *, observation: str = "estimate", params: Params | None = None,
                 sensors: str = "gy86", scenario: Scenario | None = None,
                 randomize: Mapping[str, Mapping[str, Any]] | None = None,
                 render_mode: str | None = None, width: int = 320,
                 height: int = 240) -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation: expected one of {', '.join(OBSERVATIONS)}, "
                             f"got {observation!r}")
        if sensors == "truth" and observation != "truth":
            raise ValueError(f"observation {observation!r} needs sensors 'gy86' or "
                             "'ideal', not 'truth'")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.params = params or Params()
        self.observation_mode = observation
        self.sensors = sensors
        self.scenario = scenario if scenario is not None else paper_scenario()
        self.randomize = _checked_randomization(dict(randomize or {}), self.params)
        self.render_mode = render_mode
        self._size = (width, height)
        self.fps = round(1.0 / self.params.timing.control_dt)
        self.metadata = {**self.metadata, "render_fps": self.fps}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
        if observation == "sensors":
            self.observation_space = spaces.Dict({
                "imu": spaces.Box(*_INT16, shape=(6,), dtype=np.int32),
                "encoders": spaces.Box(_INT64.min, _INT64.max, shape=(2,), dtype=np.int64),
            })
        else:
            self.observation_space = spaces.Box(-np.inf, np.inf, shape=(6,),
                                                dtype=np.float64)
        self._pool = SimulationPool(size=2)
        self._loop: ClosedLoop | None = None
        self._x = np.zeros(6)
        self._rows: list[np.void] = []
        self.episode_params = self.params
        """The present episode's parameters (randomized ones drawn at reset)."""
        self._scene: Any = None

    # --- Gymnasium's interface ------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode: redraw the randomized values, build the loop (calibration and
        warm-up included), sense t_0.

        ``info``: ``seed``, the run seed drawn from :attr:`np_random` (``twin simulate
        --seed`` with it and the episode's parameters makes the same run), and
        ``randomized``, the values drawn for this episode by name.
        """
        super().reset(seed=seed)
        run_seed = int(self.np_random.integers(0, 2**63))
        drawn = {name: float(draw_random(table, self.np_random, 1, name)[0])
                 for name, table in self.randomize.items()}
        overrides = {k: v for k, v in drawn.items() if k not in INITIAL_SETTINGS}
        self.episode_params = self.params.replace(overrides) if overrides else self.params
        scenario = self.scenario
        if set(drawn) & set(INITIAL_SETTINGS):
            initial = scenario.initial
            initial = dataclasses.replace(
                initial, roll=np.deg2rad(drawn.get("roll0_deg", np.rad2deg(initial.roll))),
                pitch=np.deg2rad(drawn.get("pitch0_deg", np.rad2deg(initial.pitch))))
            scenario = dataclasses.replace(scenario, initial=initial)
        if self._loop is not None:
            self._loop.close()
        self._loop = ClosedLoop(self.episode_params, controller=_env_sets_the_duties,
                                sensors=self.sensors, seed=run_seed, scenario=scenario,
                                pool=self._pool)
        self._rows = []
        self._x = self._loop.sense()
        return self._observation(), {"seed": run_seed, "randomized": drawn}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Hold the duties ``action`` (2,) for one control period and sense the next step.

        Duties beyond ±1 saturate where the robot saturates them (the actuator chain
        clips them), as a controller's do in ``twin simulate``.
        """
        loop = self._loop
        if loop is None:
            raise RuntimeError("call reset() before step()")
        if loop.fell:
            raise RuntimeError("the episode has terminated (the robot fell): call reset()")
        duty = np.asarray(action, dtype=float).reshape(2)
        self._rows.append(loop.actuate(duty))
        self._x = loop.sense()
        return (self._observation(), self._reward(duty), loop.fell, False,
                {"t": loop.k * self.episode_params.timing.control_dt})

    def render(self) -> np.ndarray | None:
        """The robot at the present step as a (height, width, 3) uint8 image."""
        if self.render_mode is None:
            return None
        if self._loop is None:
            raise RuntimeError("call reset() before render()")
        from twin.video import Scene, VideoSettings, travel_and_joint_angles

        world = SimulationPool.world(self.episode_params)
        if self._scene is None or SimulationPool.world(self._scene.sim.params) != world:
            if self._scene is not None:
                self._scene.close()
            width, height = self._size
            self._scene = Scene(self.episode_params, VideoSettings(width=width, height=height))
        present = runlog.blank_values()
        for name, value in zip(runlog.STATE_NAMES, self._loop.true_values, strict=True):
            present[runlog.column_index(f"true_{name}")] = value
        table = np.array([*self._rows, runlog.row_from_values(present)], dtype=runlog.DTYPE)
        travel, rw_angle, wheel_angle = travel_and_joint_angles(table, self.episode_params,
                                                                "true")
        state = np.asarray(self._loop.true_values)
        return self._scene.render(state, float(travel[-1]),
                                  (float(rw_angle[-1]), float(wheel_angle[-1])))

    def close(self) -> None:
        """Close the episode's world, the pool of built worlds and the renderer."""
        if self._loop is not None:
            self._loop.close()
            self._loop = None
        self._pool.close()
        if self._scene is not None:
            self._scene.close()
            self._scene = None

    @property
    def loop(self) -> ClosedLoop | None:
        """The present episode's closed loop (None before the first reset)."""
        return self._loop

    # --- what the agent gets --------------------------------------------------------
    def episode_log(self) -> np.ndarray:
        """The episode so far as a run log (:mod:`twin.runlog`), one row per step taken:
        what ``twin simulate`` writes as ``run.csv``."""
        return np.array(self._rows, dtype=runlog.DTYPE) if self._rows else runlog.empty(0)

    def _observation(self) -> Any:
        loop = self._loop
        assert loop is not None
        if self.observation_mode == "estimate":
            return np.array(self._x, dtype=np.float64)
        if self.observation_mode == "truth":
            return np.array(loop.true_values, dtype=np.float64)
        assert loop.reading is not None
        return {"imu": np.array(loop.reading.imu, dtype=np.int32),
                "encoders": np.array([loop.reading.enc_rw, loop.reading.enc_wheel],
                                     dtype=np.int64)}

    def _reward(self, duty: np.ndarray) -> float:
        """``1 − TILT_WEIGHT (φ² + ψ²) / φ_max² − DUTY_WEIGHT (u_r² + u_w²)`` at the new
        step, φ_max the fall angle: 1 per step upright and still, less for tilt and
        effort (docs/gym.md)."""
        assert self._loop is not None
        x = self._loop.true_values
        roll, pitch = x[runlog.STATE_NAMES.index("roll")], x[runlog.STATE_NAMES.index("pitch")]
        limit = np.deg2rad(self.episode_params.run.fall_angle_deg)
        u = np.clip(duty, -1.0, 1.0)
        return float(1.0 - TILT_WEIGHT * (roll**2 + pitch**2) / limit**2
                     - DUTY_WEIGHT * float(u @ u))


def _checked_randomization(randomize: dict[str, Mapping[str, Any]],
                           params: Params) -> dict[str, Mapping[str, Any]]:
    """``randomize`` checked now, so a bad name or range fails at ``make``, not at reset.

    Raises
    ------
    ValueError
        An unknown or non-float name, a wrong range table, or a range bound the
        parameter does not allow.
    """
    defaults = params.flat()
    for name, table in randomize.items():
        if name not in INITIAL_SETTINGS:
            if name not in defaults:
                raise ValueError(f"randomize: {name}: unknown parameter")
            if not isinstance(defaults[name], float):
                raise ValueError(f"randomize: {name}: only float parameters can be drawn")
        if not isinstance(table, Mapping):
            raise ValueError(f"randomize: {name}: expected {{ low, high, dist }}")
        try:
            draw_random(table, np.random.default_rng(0), 1, f"randomize: {name}")
            if name not in INITIAL_SETTINGS:
                for bound in ("low", "high"):
                    params.replace({name: float(table[bound])})
        except (SpecError, ParameterError) as exc:
            raise ValueError(str(exc)) from None
    return randomize


gymnasium.register(id=ENV_ID, entry_point="twin.envs:UnicycleTwinEnv",
                   max_episode_steps=round(EPISODE_SECONDS / Params().timing.control_dt))
