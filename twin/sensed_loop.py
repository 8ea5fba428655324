"""The closed loop with sensors, estimator and actuator non-idealities.

Per control period Ts (100 Hz), with the physics at 1 kHz::

    truth (PyBullet) -> SensorSuite (IMU counts, encoder counts)
      -> Estimator (Kalman) -> controller -> ActuatorChain.command (delay, PWM, dead-zone)
      -> every physics step: motor model (twin.motor) at the motor's speed
         -> backlash transmission (if any) -> joint torques, scenario impulses -> step

The estimator and controller see only the readings. The IMU's accelerometer gets the
specific force at its mounting point from the point's velocity finite-differenced over
the last physics step before the read (tangential, centripetal and travel terms all
included). With backlash the motor's stator reaction ``−(τ_m − τ_mesh)`` (the torque that
spins the rotor up) is applied to the body about the joint axis, so angular momentum is
conserved when the rotor is free.

Randomness: :func:`twin.sensing.spawn_generators` from the run seed; the same seed gives
a byte-identical run log.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator

import numpy as np

from twin import runlog
from twin.controllers import (
    SurveyLqr,
    SurveyPid,
    restoring_sign,
    survey_lqr_gain,
)
from twin.estimator import Estimator
from twin.loop import RunResult
from twin.lqr import StateFeedback, lqr_gain
from twin.model import derived_model, paper_model
from twin.motor import DutyFilter, motor_torque
from twin.params import Params
from twin.scenario import Scenario
from twin.sensing import ActuatorChain, SensorSuite, spawn_generators
from twin.simulation import Simulation

CONTROLLERS: tuple[str, ...] = ("lqr", "pid", "survey-lqr")
ROLL = slice(0, 3)
PITCH = slice(3, 6)


def make_controller(name: str, params: Params) -> Callable[[np.ndarray], np.ndarray]:
    """A controller by CLI name.

    ``lqr``: the paper's DLQR (``twin.lqr``, gain per ``params.lqr.gain_source``);
    ``pid``: the survey's PIDs; ``survey-lqr``: the survey's Q, R designed on the
    model ``params.lqr.gain_source`` names ('printed' falls back to the paper model).
    """
    ts = params.timing.control_dt
    supply = (params.motor_rw.supply_voltage, params.motor_wheel.supply_voltage)
    model = derived_model(params) if params.lqr.gain_source == "derived" else paper_model()
    if name == "lqr":
        return StateFeedback(lqr_gain(params))
    if name == "pid":
        signs = (restoring_sign(model.B[2, 0]), restoring_sign(model.B[5, 1]))
        return SurveyPid(ts, supply, signs)
    if name == "survey-lqr":
        k_r = survey_lqr_gain(model.A[ROLL, ROLL], model.B[ROLL, 0:1], supply[0], ts)
        k_p = survey_lqr_gain(model.A[PITCH, PITCH], model.B[PITCH, 1:2], supply[1], ts)
        return SurveyLqr(k_r, k_p, ts, supply)
    raise ValueError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {name!r}")


def scenario_state(scenario: Scenario) -> np.ndarray:
    """The scenario's initial state in the paper's order."""
    x = np.zeros(6)
    names = runlog.STATE_NAMES
    x[names.index("roll")] = scenario.initial.roll
    x[names.index("pitch")] = scenario.initial.pitch
    x[names.index("roll_rate")] = scenario.initial.roll_rate
    x[names.index("pitch_rate")] = scenario.initial.pitch_rate
    return x


class SensedLoop:
    """One run with sensors: see the module docstring.

    Parameters
    ----------
    params
        All parameters.
    controller
        ``"lqr"``, ``"pid"``, ``"survey-lqr"`` or a callable (6,) -> (2,).
    sensors
        ``"gy86"`` (the MPU-6050 model) or ``"ideal"`` (error-free readings).
    seed
        Run seed.
    scenario
        Initial condition and impulses.
    sim
        Reuse a simulation (reset here).
    """

    def __init__(self, params: Params | None = None, *,
                 controller: str | Callable[[np.ndarray], np.ndarray] = "lqr",
                 sensors: str = "gy86", seed: int = 0, scenario: Scenario | None = None,
                 sim: Simulation | None = None) -> None:
        self.params = p = params or Params()
        self.scenario = scenario or Scenario()
        gens = spawn_generators(seed)
        self.sensors = SensorSuite(p, gens["imu"], sensors)
        # The filter's covariances always come from the GY-86 model (a filter designed for
        # the real sensor); the encoder resolution is the one the sensors really have.
        enc = p.encoders.ideal() if sensors == "ideal" else p.encoders
        self.estimator = Estimator(dataclasses.replace(p, encoders=enc))
        self.controller = (make_controller(controller, p) if isinstance(controller, str)
                           else controller)
        self.act = ActuatorChain(p)
        self.sim = sim if sim is not None else Simulation(p)
        self._owns_sim = sim is None
        dt = p.timing.physics_dt
        self.filters = (DutyFilter(p.motor_rw.lpf_cutoff, dt),
                        DutyFilter(p.motor_wheel.lpf_cutoff, dt))
        self.sim.reset(scenario_state(self.scenario))
        self.act.reset(self.sim.joint_angles())
        self.k = 0
        self.fell = False
        self._limit = np.deg2rad(p.run.fall_angle_deg)
        self._v_prev = self._point_velocity()[1]
        self._warm_up()

    def _warm_up(self) -> None:
        """Run the estimator on the robot held still at its initial pose (no physics).

        The firmware's filter runs while the robot is held before release; without this
        the first samples' large gain lets the release transient's linear acceleration
        into the angle and bias estimates.
        """
        p = self.params
        n = round(p.estimator.warmup_s / p.timing.control_dt)
        kin = self.sim.body_kinematics()
        q = self.sim.joint_angles()
        angles = (self.act.motor_angle(0, q[0]), self.act.motor_angle(1, q[1]))
        for _ in range(n):
            reading = self.sensors.read(kin.rotation, np.zeros(3), np.zeros(3), *angles)
            self.estimator.update(reading.imu, reading.enc_rw, reading.enc_wheel)

    def _point_velocity(self) -> tuple[object, np.ndarray]:
        kin = self.sim.body_kinematics()
        r = kin.rotation @ self.sensors.mount
        return kin, kin.velocity + np.cross(kin.omega, r)

    def step(self) -> np.void:
        """One control period; returns its run-log row."""
        p, sim, act = self.params, self.sim, self.act
        x_true = sim.true_state()
        kin, v_point = self._point_velocity()
        accel = (v_point - self._v_prev) / p.timing.physics_dt
        q_rw, q_wheel = sim.joint_angles()
        reading = self.sensors.read(kin.rotation, kin.omega, accel,  # type: ignore[attr-defined]
                                    act.motor_angle(0, q_rw), act.motor_angle(1, q_wheel))
        x_est = self.estimator.update(reading.imu, reading.enc_rw, reading.enc_wheel)
        duty_cmd = np.asarray(self.controller(x_est), dtype=float)
        duty = act.command(duty_cmd)
        motors = (p.motor_rw, p.motor_wheel)
        backlash = act.has_backlash
        n = p.timing.substeps
        dt = p.timing.physics_dt
        torque_sum = np.zeros(2)
        for i in range(n):
            t = (self.k * p.timing.control_dt_us + i * p.timing.physics_dt_us) * 1e-6
            speeds = sim.joint_speeds()
            angles = sim.joint_angles() if backlash else (0.0, 0.0)
            taus = [0.0, 0.0]
            for j in (0, 1):
                w_m = act.motor_speed(j, speeds[j])
                tau_m = motor_torque(motors[j], self.filters[j](duty[j]), w_m, act.voltage)
                taus[j] = act.joint_torque(j, tau_m, angles[j], speeds[j], dt)
                if backlash and taus[j] != tau_m:
                    axis = sim.body_kinematics().rotation[:, 0 if j == 0 else 1]
                    sim.apply_body_torque(-(tau_m - taus[j]) * axis)
                torque_sum[j] += tau_m
            sim.apply_joint_torques(taus[0], taus[1])
            for imp in self.scenario.active(t):
                if imp.kind == "force":
                    h = p.robot.body_com_height if imp.height is None else imp.height
                    sim.apply_body_force(imp.vector, np.array([0.0, 0.0, h]))
                else:
                    sim.apply_body_torque(imp.vector)
            act.draw((act.motor_speed(0, speeds[0]), act.motor_speed(1, speeds[1])), dt)
            sim.step()
            if i == n - 2:
                self._v_prev = self._point_velocity()[1]
        if n == 1:
            self._v_prev = v_point
        row = runlog.empty(1)[0]
        row["t_us"] = self.k * p.timing.control_dt_us
        row["seq"] = self.k
        for j, name in enumerate(runlog.STATE_NAMES):
            row[f"true_{name}"] = x_true[j]
            row[f"est_{name}"] = x_est[j]
        for j, axis in enumerate(runlog.IMU_AXES):
            row[f"imu_{axis}"] = int(reading.imu[j])
        row["enc_rw"], row["enc_wheel"] = reading.enc_rw, reading.enc_wheel
        row["duty_rw"], row["duty_wheel"] = duty_cmd
        row["torque_rw"], row["torque_wheel"] = torque_sum / n
        row["battery_v"] = act.voltage
        self.k += 1
        if abs(x_true[1]) > self._limit or abs(x_true[4]) > self._limit:
            self.fell = True
        return row

    def close(self) -> None:
        """Release the simulation if this loop created it."""
        if self._owns_sim:
            self.sim.close()


def stream_sensed(params: Params | None = None, *, seconds: float, **kwargs: object
                  ) -> Iterator[np.void]:
    """Yield rows for ``seconds`` of simulated time; stops after the row that fell."""
    params = params or Params()
    loop = SensedLoop(params, **kwargs)  # type: ignore[arg-type]
    try:
        for _ in range(round(seconds * 1e6 / params.timing.control_dt_us)):
            yield loop.step()
            if loop.fell:
                return
    finally:
        loop.close()


def simulate_sensed(params: Params | None = None, *, seconds: float = 10.0,
                    **kwargs: object) -> RunResult:
    """Run the sensed closed loop; the :class:`twin.loop.RunResult` of the run."""
    params = params or Params()
    start = time.perf_counter()
    rows = list(stream_sensed(params, seconds=seconds, **kwargs))
    wall = time.perf_counter() - start
    table = np.array(rows, dtype=runlog.DTYPE) if rows else runlog.empty(0)
    limit = np.deg2rad(params.run.fall_angle_deg)
    fell = bool(len(table)) and bool(
        np.any(np.abs(table["true_roll"]) > limit) or np.any(np.abs(table["true_pitch"]) > limit)
    )
    return RunResult(table, fell, len(table) * params.timing.control_dt, wall, params)


def estimator_rms_deg(rows: np.ndarray) -> dict[str, float]:
    """RMS of estimate minus truth [deg] for roll and pitch."""
    return {a: float(np.degrees(np.sqrt(np.mean((rows[f"est_{a}"] - rows[f"true_{a}"]) ** 2))))
            for a in ("roll", "pitch")}
