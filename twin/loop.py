"""The closed loop: sensors, estimator and controller at 100 Hz; motor model, actuator
non-idealities and physics at 1 kHz; one run-log row per control step.

Per control period Ts::

    truth (PyBullet) -> SensorSuite (IMU counts, encoder counts)
      -> Estimator (Kalman) -> controller -> ActuatorChain.command (delay, PWM, dead-zone)
      -> every physics step: twin.motor.Actuator (duty low-pass, motor law, gearbox
         with backlash if any) -> joint torques, scenario impulses -> step

``sensors="truth"`` skips the sensors and the estimator and feeds the controller the true
state (the paper's Sec. V simulation); ``"ideal"`` reads error-free sensors through the
same estimator; ``"gy86"`` (the default) reads the MPU-6050 and encoder models. The
estimator and controller never see the truth otherwise.

Timing (integers, µs): at t_k = k Ts the loop samples, estimates and sets the duties,
which hold for the next Ts (zero-order hold, as eqs. 23–29 assume). The row for step k
holds the state, readings and estimate at t_k, the duties set at t_k and the motor
torques averaged over [t_k, t_k + Ts).

The accelerometer reads the specific force at its mounting point, from the point's
velocity differenced over the last physics step before the read (tangential, centripetal
and travel terms included). Randomness: :func:`twin.sensing.spawn_generators` from the
run seed; the same seed gives a byte-identical run log.

Speed: the control step works on Python floats and reads PyBullet once for the body and
once for the joints (that joint read also serves the first physics step); each physics
step is one :meth:`twin.motor.Actuator.apply` and one simulation step. A loop builds its
own PyBullet world unless it is given one (``sim``) or a
:class:`twin.simulation.SimulationPool` to take one from (``pool``); a loop is a context
manager, and leaving it (or :meth:`ClosedLoop.close`) closes its world or hands it back
to the pool. Costs per layer: docs/sensors-and-control.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from twin import runlog
from twin.controllers import make_controller
from twin.estimator import Estimator
from twin.limits import check_scenario, check_seconds, check_seed
from twin.motor import Actuator
from twin.params import ParameterError, Params
from twin.scenario import Impulse, Initial, Scenario
from twin.sensing import ActuatorChain, Reading, SensorSuite, spawn_generators
from twin.simulation import JointState, Simulation, SimulationPool, body_point_velocity

Controller = Callable[[np.ndarray], np.ndarray]
SENSOR_MODES: tuple[str, ...] = ("gy86", "ideal", "truth")
PHASES: tuple[str, ...] = ("calibrate", "hold", "run")
"""What the robot is doing when a reading is taken: on the level jig before the run
(:meth:`ClosedLoop._calibrate`), held still at its initial pose (the warm-up), running."""


@runtime_checkable
class ReadingObserver(Protocol):
    """A controller that also sees every raw reading, e.g. a firmware in the loop.

    The loop calls :meth:`observe` for each reading it takes (calibration and hold
    readings at start-up included), before it calls the controller with its own
    estimate for a ``"run"`` reading; such a controller may ignore that estimate and
    answer from the readings.
    """

    def observe(self, phase: str, reading: Reading, battery_v: float) -> None:
        """One reading: ``phase`` in :data:`PHASES`, supply voltage [V]."""

_TRUE = runlog.column_span([f"true_{s}" for s in runlog.STATE_NAMES])
_EST = runlog.column_span([f"est_{s}" for s in runlog.STATE_NAMES])
_IMU = runlog.column_span([f"imu_{a}" for a in runlog.IMU_AXES])
_COL = {name: runlog.column_index(name) for name in (
    "t_us", "seq", "enc_rw", "enc_wheel", "duty_rw", "duty_wheel", "torque_rw",
    "torque_wheel", "battery_v")}
"""Where the loop's values go in a run-log row (see :func:`twin.runlog.row_from_values`)."""
_ROLL, _PITCH = runlog.STATE_NAMES.index("roll"), runlog.STATE_NAMES.index("pitch")


def paper_scenario(roll0_deg: float = -5.0, pitch0_deg: float = 5.0) -> Scenario:
    """The paper's Sec. V scenario: released at rest from φ0, ψ0 [deg], no impulses."""
    return Scenario(name="initial-tilt",
                    initial=Initial(roll=np.deg2rad(roll0_deg), pitch=np.deg2rad(pitch0_deg)))


class ClosedLoop:
    """One run of the twin (see the module docstring).

    Parameters
    ----------
    params
        All parameters; ``params.timing`` fixes the physics and control rates.
    controller
        ``"lqr"`` (default), ``"pid"``, ``"survey-lqr"`` or a callable (6,) -> (2,) duties;
        a callable that is also a :class:`ReadingObserver` sees every raw reading.
    sensors
        ``"gy86"`` (default), ``"ideal"`` or ``"truth"``.
    seed
        Run seed; every stochastic part draws from its own stream spawned from it.
    scenario
        Initial condition and impulses (default: the paper's −5°/+5° release).
    sim
        Run on this simulation of ``params``' world (it is reset here; the caller keeps
        it open).
    pool
        Take the simulation from this pool of built worlds and hand it back on
        :meth:`close` (ignored when ``sim`` is given); without either, the loop builds a
        simulation of its own and closes it on :meth:`close`. The run's log is the same
        bytes either way (``tests/test_loop_sensors.py``).
    x0
        Full initial state (paper's order, wheel speeds included), replacing the
        scenario's initial condition; used to restart the twin from a logged state.
    """

    def __init__(self, params: Params | None = None, *,
                 controller: str | Controller = "lqr", sensors: str = "gy86", seed: int = 0,
                 scenario: Scenario | None = None, sim: Simulation | None = None,
                 pool: SimulationPool | None = None, x0: np.ndarray | None = None) -> None:
        if sensors not in SENSOR_MODES:
            raise ValueError(f"sensors: expected one of {', '.join(SENSOR_MODES)}, "
                             f"got {sensors!r}")
        self.params = p = params or Params()
        self.scenario = scenario if scenario is not None else paper_scenario()
        check_seed(seed)
        if x0 is None:
            check_scenario(self.scenario, p)
        elif not np.all(np.isfinite(x0)):
            raise ParameterError(f"x0: the initial state must be finite, got {list(x0)}")
        self.sensor_mode = sensors
        self.controller = (make_controller(controller, p) if isinstance(controller, str)
                           else controller)
        self._observer = (self.controller if isinstance(self.controller, ReadingObserver)
                          else None)
        if self._observer is not None and sensors == "truth":
            raise ValueError("a controller that reads the sensors needs sensors 'gy86' "
                             "or 'ideal', not 'truth'")
        self.act = ActuatorChain(p)
        self.actuator = Actuator(p)
        if sim is not None and SimulationPool.world(sim.params) != SimulationPool.world(p):
            raise ValueError("sim: built for other robot, contact or timing parameters")
        self._pool = pool if sim is None else None
        self._own_sim = sim is None
        if sim is not None:
            self.sim = sim
        elif pool is not None:
            self.sim = pool.acquire(p)
        else:
            self.sim = Simulation(p)
        self.sim.reset(self.scenario.initial_state() if x0 is None else x0)
        self.actuator.reset(self.sim.joint_state())
        self.k = 0
        self.fell = False
        self._sensed: tuple[list[float | int], JointState] | None = None
        self.true_values: list[float] = []
        """The true state at the last :meth:`sense` (paper's order)."""
        self.reading: Reading | None = None
        """The raw readings of the last :meth:`sense` (None with ``sensors="truth"``)."""
        self._limit = np.deg2rad(p.run.fall_angle_deg)
        self.sensors: SensorSuite | None = None
        self.estimator: Estimator | None = None
        if sensors != "truth":
            gens = spawn_generators(seed)
            self.sensors = SensorSuite(p, gens["imu"], sensors)
            # The filter's covariances always come from the GY-86 model (a filter designed
            # for the real sensor); the encoder resolution is the one the sensors have.
            enc = p.encoders.ideal() if sensors == "ideal" else p.encoders
            self.estimator = Estimator(dataclasses.replace(p, encoders=enc))
            mount, com_height = self.sensors.mount, p.robot.body_com_height
            self._imu_from_com = (mount[0], mount[1], mount[2] - com_height)
            """The IMU's position from the body's centre of mass, body axes [m]."""
            self._v_prev = self._point_velocity()
            self._calibrate()
            self._warm_up()

    # --- start-up, as the firmware does it -------------------------------------------
    def _still_readings(self, rotation: tuple[float, ...], n: int) -> Iterator[Reading]:
        """``n`` readings of the robot held still at ``rotation`` (world from body, its 9
        entries row by row).

        Nothing moves and the physics is not stepped, so the encoder angles are read
        once; only the sensors' noise and bias walk change from one reading to the next.
        """
        assert self.sensors is not None
        angles = self.actuator.motor_angles(self.sim.joint_angles())
        rest = (0.0, 0.0, 0.0)
        for _ in range(n):
            yield self.sensors.read(rotation, rest, rest, *angles)

    def _calibrate(self) -> None:
        """Level calibration: average the IMU on a level jig before the run.

        The firmware takes the accelerometer's upright tilt (mounting error, zero-g
        offsets, scale errors at 1 g) and the gyro's zero-rate offset as its zero
        (``params.estimator.calibration_s``; 0 disables it). Noise averages down by
        √n; the bias random walk after calibration is not removed.
        """
        assert self.sensors is not None and self.estimator is not None
        n = round(self.params.estimator.calibration_s / self.params.timing.control_dt)
        if n == 0:
            return
        level = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        readings = []
        for reading in self._still_readings(level, n):
            if self._observer is not None:
                self._observer.observe("calibrate", reading, self.act.voltage)
            readings.append(reading.imu)
        self.estimator.calibrate(np.asarray(readings))

    def _warm_up(self) -> None:
        """Run the estimator on the robot held still at its initial pose (no physics).

        The firmware's filter runs while the robot is held before release; without this
        the first samples' large gain lets the release transient's linear acceleration
        into the angle and bias estimates.
        """
        assert self.sensors is not None and self.estimator is not None
        n = round(self.params.estimator.warmup_s / self.params.timing.control_dt)
        rotation = self.sim.body_motion().rotation
        for reading in self._still_readings(rotation, n):
            if self._observer is not None:
                self._observer.observe("hold", reading, self.act.voltage)
            self.estimator.update(reading.imu, reading.enc_rw, reading.enc_wheel)

    def _point_velocity(self) -> tuple[float, float, float]:
        """World velocity [m/s] of the IMU's mounting point at the present step."""
        return body_point_velocity(self.sim.body_motion(), self._imu_from_com)

    # --- one control period --------------------------------------------------------
    def step(self) -> np.void:
        """Run one control period and return its log row."""
        return self.actuate(self.controller(self.sense()))

    def sense(self) -> np.ndarray:
        """Sample the present step t_k: the truth, the readings and the estimate.

        Returns the controller's input (the estimate, or the true state with
        ``sensors="truth"``) as a fresh (6,) array; :attr:`true_values` and
        :attr:`reading` hold the true state and the raw readings of t_k. :meth:`step` is
        ``actuate(controller(sense()))``; a caller that chooses the duties itself (the
        Gymnasium environment, :mod:`twin.envs`) calls the two halves, one ``sense`` per
        ``actuate``. :attr:`fell` tells whether the robot is past the fall angle at t_k.

        Raises
        ------
        RuntimeError
            The last ``sense`` has not been answered by an :meth:`actuate` (a second
            sample of the same step would run the estimator twice on it).
        """
        if self._sensed is not None:
            raise RuntimeError("sense() again before actuate(): the step is sampled once")
        p, sim = self.params, self.sim
        body = sim.body_motion()
        joints = sim.joint_state()
        true_values = sim.true_state_values(body, joints)
        row = runlog.blank_values()
        row[_TRUE] = true_values
        if self.sensors is None or self.estimator is None:
            x_ctrl = np.array(true_values)
        else:
            dt = p.timing.physics_dt
            v_point = body_point_velocity(body, self._imu_from_com)
            accel = [(v - v0) / dt for v, v0 in zip(v_point, self._v_prev, strict=True)]
            reading = self.sensors.read(body.rotation, body.omega, accel,
                                        *self.actuator.motor_angles(joints))
            self.reading = reading
            if self._observer is not None:
                self._observer.observe("run", reading, self.act.voltage)
            x_ctrl = self.estimator.update(reading.imu, reading.enc_rw, reading.enc_wheel)
            row[_EST] = x_ctrl.tolist()
            row[_IMU] = [int(c) for c in reading.imu.tolist()]
            row[_COL["enc_rw"]] = reading.enc_rw
            row[_COL["enc_wheel"]] = reading.enc_wheel
        self.true_values = true_values
        if abs(true_values[_ROLL]) > self._limit or abs(true_values[_PITCH]) > self._limit:
            self.fell = True
        self._sensed = (row, joints)
        return x_ctrl

    def actuate(self, duty: np.ndarray) -> np.void:
        """Set the duties (2,) for the period from the last :meth:`sense` and run it.

        Returns the period's log row (the duties as commanded, before the actuator's
        clipping, delay, PWM steps and dead-zone).

        Raises
        ------
        RuntimeError
            No :meth:`sense` since the last ``actuate``.
        """
        if self._sensed is None:
            raise RuntimeError("actuate() needs a sense() of the present step first")
        (row, joints), self._sensed = self._sensed, None
        p, act = self.params, self.act
        duty_cmd = np.asarray(duty, dtype=float)
        applied = act.command(duty_cmd)
        torque_rw, torque_wheel = self._run_physics(float(applied[0]), float(applied[1]),
                                                    joints)
        row[_COL["t_us"]] = self.k * p.timing.control_dt_us
        row[_COL["seq"]] = self.k
        row[_COL["duty_rw"]], row[_COL["duty_wheel"]] = duty_cmd.tolist()
        row[_COL["torque_rw"]], row[_COL["torque_wheel"]] = torque_rw, torque_wheel
        row[_COL["battery_v"]] = act.voltage
        self.k += 1
        return runlog.row_from_values(row)

    def _run_physics(self, duty_rw: float, duty_wheel: float,
                     joints: JointState | None) -> tuple[float, float]:
        """The physics steps of one control period; returns the mean motor torques.

        ``joints`` is the joints' state at the period's start (already read for the
        state); the actuator reads the joints anew at each later step (the motors'
        back-EMF and friction need their speeds).
        """
        p, sim, act, actuator = self.params, self.sim, self.act, self.actuator
        n = p.timing.substeps
        dt = p.timing.physics_dt
        sagging = act.battery.model != "constant"
        impulses = self.scenario.impulses
        # the IMU point's velocity one physics step before the next read (module docstring)
        i_velocity = n - 2 if self.sensors is not None else -1
        sum_rw = sum_wheel = 0.0
        voltage = act.voltage
        for i in range(n):
            tau_rw, tau_wheel = actuator.apply(sim, duty_rw, duty_wheel, voltage, joints)
            joints = None  # read anew at each later step, as far as the actuator needs
            if sagging:  # the next step's supply, after this step's draw
                voltage = act.draw(actuator.speeds, dt)
            if impulses:
                self._apply_impulses((self.k * p.timing.control_dt_us
                                      + i * p.timing.physics_dt_us) * 1e-6)
            sim.step()
            sum_rw += tau_rw
            sum_wheel += tau_wheel
            if i == i_velocity:
                self._v_prev = self._point_velocity()
        if self.sensors is not None and n == 1:
            self._v_prev = self._point_velocity()
        return sum_rw / n, sum_wheel / n

    def add_impulse(self, impulse: Impulse) -> None:
        """Add a push decided during the run (a key in ``--gui``, :mod:`twin.gui`) to the
        scenario's impulses; it acts from the next control period that reaches its
        ``t`` [s], through the same path as the scenario file's pushes."""
        self.scenario = dataclasses.replace(self.scenario,
                                            impulses=(*self.scenario.impulses, impulse))

    def _apply_impulses(self, t: float) -> None:
        p, sim = self.params, self.sim
        for imp in self.scenario.active(t):
            if imp.kind == "force":
                h = p.robot.body_com_height if imp.height is None else imp.height
                sim.apply_body_force(imp.vector, np.array([0.0, 0.0, h]))
            else:
                sim.apply_body_torque(imp.vector)

    def close(self) -> None:
        """Hand the simulation back to its pool, or close it if the loop built it.

        A simulation passed as ``sim`` stays open (its owner closes it). Closing twice
        does nothing.
        """
        if not self._own_sim:
            return
        self._own_sim = False
        if self._pool is not None:
            self._pool.release(self.sim)
        else:
            self.sim.close()

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def stream(params: Params | None = None, *, seconds: float, seed: int = 0,
           roll0_deg: float = -5.0, pitch0_deg: float = 5.0,
           controller: str | Controller = "lqr", sensors: str = "gy86",
           scenario: Scenario | None = None, gui: bool = False,
           pool: SimulationPool | None = None) -> Iterator[np.void]:
    """Yield one run-log row per control step for ``seconds`` of simulated time.

    Stops early (after yielding the row that crossed the limit) when the robot falls.
    ``scenario`` replaces ``roll0_deg``/``pitch0_deg`` when given; ``gui`` opens
    PyBullet's window instead of the headless DIRECT mode (it needs a display), on the
    robot, with its tilt and duties and the arrow keys to push it (:mod:`twin.gui`);
    ``pool`` lends the headless world (:class:`ClosedLoop`).
    """
    params = params or Params()
    scenario = scenario if scenario is not None else paper_scenario(roll0_deg, pitch0_deg)
    seconds = check_seconds(seconds, params)
    check_scenario(scenario, params, seconds)
    with contextlib.ExitStack() as stack:
        sim = stack.enter_context(Simulation(params, gui=True)) if gui else None
        loop = stack.enter_context(ClosedLoop(params, controller=controller, sensors=sensors,
                                              seed=seed, scenario=scenario, sim=sim,
                                              pool=pool))
        viewer = None
        if gui:
            from twin.gui import Viewer

            viewer = Viewer(loop)
        for _ in range(round(seconds * 1e6 / params.timing.control_dt_us)):
            row = loop.step()
            if viewer is not None:
                viewer.update(row)
            yield row
            if loop.fell:
                return


@dataclass(frozen=True)
class RunResult:
    """A finished run: its log table, whether it fell, and the wall time it took."""

    rows: np.ndarray
    fell: bool
    seconds: float
    wall_seconds: float
    params: Params

    @property
    def rt_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.seconds / self.wall_seconds if self.wall_seconds > 0 else float("inf")


def simulate(params: Params | None = None, *, seconds: float = 10.0, seed: int = 0,
             roll0_deg: float = -5.0, pitch0_deg: float = 5.0,
             controller: str | Controller = "lqr", sensors: str = "gy86",
             scenario: Scenario | None = None, gui: bool = False,
             on_row: Callable[[np.void], None] | None = None,
             pool: SimulationPool | None = None) -> RunResult:
    """Run the closed loop and return the whole log (the paper's scenario by default).

    ``on_row`` is called with every row as it is made (a progress display, or the CLI's
    real-time pacing of ``--gui``); the loop itself never waits on the wall clock.
    ``pool`` lends a built world (runs one after another save building it each time;
    the log is the same bytes with or without it).
    """
    params = params or Params()
    start = time.perf_counter()
    seconds = check_seconds(seconds, params)  # before the table is made
    # one table of the run's length, filled in place: 208 bytes per control step
    # (twin.limits.MAX_SECONDS bounds it), never an object per row
    table = runlog.empty(round(seconds * 1e6 / params.timing.control_dt_us))
    n = 0
    for row in stream(params, seconds=seconds, seed=seed, roll0_deg=roll0_deg,
                      pitch0_deg=pitch0_deg, controller=controller, sensors=sensors,
                      scenario=scenario, gui=gui, pool=pool):
        table[n] = row
        n += 1
        if on_row is not None:
            on_row(row)
    wall = time.perf_counter() - start
    table = table if n == len(table) else table[:n].copy()  # a fall ends it early
    limit = np.deg2rad(params.run.fall_angle_deg)
    fell = bool(len(table)) and bool(
        np.any(np.abs(table["true_roll"]) > limit) or np.any(np.abs(table["true_pitch"]) > limit)
    )
    return RunResult(table, fell, len(table) * params.timing.control_dt, wall, params)
