"""The closed loop: controller at 100 Hz, motor model and physics at 1 kHz, one log row per
control step.

Timing (integers, µs): at each control instant t_k = k Ts the controller reads the state
and sets the duties, which hold for the next Ts (zero-order hold, as eqs. 23–29 assume).
During that period the motor model (:mod:`twin.motor`) turns duty and joint speed into a
joint torque at every physics step. The row for step k holds the state at t_k, the duties
set at t_k, and the motor torques averaged over [t_k, t_k + Ts).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from twin import runlog
from twin.lqr import StateFeedback, lqr_gain
from twin.motor import DutyFilter, motor_torque
from twin.params import Params
from twin.simulation import Simulation

Controller = Callable[[np.ndarray], np.ndarray]


def initial_state(roll0_deg: float, pitch0_deg: float) -> np.ndarray:
    """The paper's state at rest with the given roll and pitch [deg]."""
    x = np.zeros(6)
    x[runlog.STATE_NAMES.index("roll")] = np.deg2rad(roll0_deg)
    x[runlog.STATE_NAMES.index("pitch")] = np.deg2rad(pitch0_deg)
    return x


class ClosedLoop:
    """One run of the twin: a simulation, a controller and the motor model.

    Parameters
    ----------
    params : Params
        All parameters; ``params.timing`` fixes the physics and control rates.
    controller : callable, optional
        Maps the 6-state to duties ``[duty_rw, duty_wheel]``; default the paper's LQR.
    x0 : array (6,), optional
        Initial state (paper's order); default upright at rest.
    sim : Simulation, optional
        Reuse an existing simulation (it is reset to ``x0``).
    """

    def __init__(self, params: Params | None = None, *, controller: Controller | None = None,
                 x0: np.ndarray | None = None, sim: Simulation | None = None) -> None:
        self.params = params or Params()
        self.sim = sim if sim is not None else Simulation(self.params)
        self._owns_sim = sim is None
        self.controller = controller or StateFeedback(lqr_gain(self.params))
        dt = self.params.timing.physics_dt
        self.rw_filter = DutyFilter(self.params.motor_rw.lpf_cutoff, dt)
        self.wheel_filter = DutyFilter(self.params.motor_wheel.lpf_cutoff, dt)
        self.sim.reset(x0)
        self.k = 0
        self._true_fields = [f"true_{s}" for s in runlog.STATE_NAMES]
        limit = np.deg2rad(self.params.run.fall_angle_deg)
        self._fall_limit = limit
        self.fell = False

    def step(self) -> np.void:
        """Run one control period and return its log row."""
        p = self.params
        sim = self.sim
        x = sim.true_state()
        duty = np.asarray(self.controller(x), dtype=float)
        duty_rw, duty_wheel = float(duty[0]), float(duty[1])
        sum_rw = sum_wheel = 0.0
        for _ in range(p.timing.substeps):
            w_rw, w_wheel = sim.joint_speeds()
            tau_rw = motor_torque(p.motor_rw, self.rw_filter(duty_rw), w_rw)
            tau_wheel = motor_torque(p.motor_wheel, self.wheel_filter(duty_wheel), w_wheel)
            sim.apply_joint_torques(tau_rw, tau_wheel)
            sim.step()
            sum_rw += tau_rw
            sum_wheel += tau_wheel
        n = p.timing.substeps
        values = {
            "t_us": self.k * p.timing.control_dt_us,
            "seq": self.k,
            **dict(zip(self._true_fields, x.tolist(), strict=True)),
            "duty_rw": duty_rw,
            "duty_wheel": duty_wheel,
            "torque_rw": sum_rw / n,
            "torque_wheel": sum_wheel / n,
            "battery_v": p.motor_rw.supply_voltage,
        }
        row = runlog.make_row(values)
        self.k += 1
        roll, pitch = x[1], x[4]
        if abs(roll) > self._fall_limit or abs(pitch) > self._fall_limit:
            self.fell = True
        return row

    def close(self) -> None:
        """Release the simulation if this loop created it."""
        if self._owns_sim:
            self.sim.close()


def stream(params: Params | None = None, *, seconds: float, seed: int = 0,
           roll0_deg: float = -5.0, pitch0_deg: float = 5.0,
           controller: Controller | None = None) -> Iterator[np.void]:
    """Yield one run-log row per control step for ``seconds`` of simulated time.

    Stops early (after yielding the row that crossed the limit) when the robot falls.
    ``seed`` seeds the stochastic parts (sensors, when enabled); the true-state loop is
    deterministic.
    """
    params = params or Params()
    del seed  # the true-state loop has no stochastic part
    loop = ClosedLoop(params, controller=controller, x0=initial_state(roll0_deg, pitch0_deg))
    try:
        n = round(seconds * 1e6 / params.timing.control_dt_us)
        for _ in range(n):
            yield loop.step()
            if loop.fell:
                return
    finally:
        loop.close()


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
             controller: Controller | None = None) -> RunResult:
    """Run the closed loop and return the whole log (the paper's scenario by default)."""
    params = params or Params()
    start = time.perf_counter()
    rows = list(stream(params, seconds=seconds, seed=seed, roll0_deg=roll0_deg,
                       pitch0_deg=pitch0_deg, controller=controller))
    wall = time.perf_counter() - start
    table = np.array(rows, dtype=runlog.DTYPE) if rows else runlog.empty(0)
    limit = np.deg2rad(params.run.fall_angle_deg)
    fell = bool(len(table)) and bool(
        np.any(np.abs(table["true_roll"]) > limit) or np.any(np.abs(table["true_pitch"]) > limit)
    )
    simulated = len(table) * params.timing.control_dt
    return RunResult(table, fell, simulated, wall, params)
