"""Identify the PyBullet twin's own linear model around upright, by finite differences.

For each state and input direction the twin is placed at ``±ε`` (with rolling-without-
slip velocities), the twin's actuator (:class:`twin.motor.Actuator`: the paper's motor
law, eqs. 15–16, through a rigid gearbox, and without the eq. 1 low-pass, as in the
paper's A and B) sets the joint torques, PyBullet takes ``n_steps`` physics steps,
and ``ẋ ≈ (x(n dt) − x(0)) / (n dt)``. Central differences in ε cancel the even terms.
One physics step is the default: the fast poles (−84 1/s) bias a longer window by
about λ n dt / 2. This measures what the engine really integrates — inertias as loaded, contact, the
convex rim — independently of :mod:`twin.model`.
"""

from __future__ import annotations

import numpy as np

from twin.model import LinearModel
from twin.motor import Actuator
from twin.params import Params
from twin.runlog import STATE_NAMES
from twin.simulation import Simulation

DEFAULT_STATE_STEPS = np.array([0.05, 1e-3, 0.01, 0.05, 1e-3, 0.01])
"""Perturbation per state [rad/s, rad, rad/s, rad/s, rad, rad/s]: small against the
Bryson ranges (eq. 36), large against PyBullet's float noise."""

ANGLE_RATE_PAIRS = ((STATE_NAMES.index("roll"), STATE_NAMES.index("roll_rate")),
                    (STATE_NAMES.index("pitch"), STATE_NAMES.index("pitch_rate")))

DEFAULT_INPUT_STEP = 0.01
"""Duty perturbation: 1 % of full scale."""


def linear_plant(params: Params) -> Params:
    """``params`` as the paper's A and B see the plant: no duty low-pass (eq. 1 sits
    outside them) and rigid gearboxes."""
    return params.replace({"motor_rw.lpf_cutoff": 0.0, "motor_wheel.lpf_cutoff": 0.0,
                           "actuation.backlash_rw_deg": 0.0,
                           "actuation.backlash_wheel_deg": 0.0})


def _rate(sim: Simulation, actuator: Actuator, x0: np.ndarray, u: np.ndarray,
          n_steps: int) -> np.ndarray:
    sim.reset(x0)
    actuator.reset()
    start = sim.true_state()
    p = sim.params
    for _ in range(n_steps):
        actuator.apply(sim, u[0], u[1], p.motor_rw.supply_voltage)
        sim.step()
    end = sim.true_state()
    rate = (end - start) / (n_steps * p.timing.physics_dt)
    if n_steps == 1:
        # PyBullet integrates semi-implicitly: angle[k+1] = angle[k] + dt rate[k+1].
        # The angle's derivative at the start is therefore Δangle/dt − Δrate.
        for angle, angle_rate in ANGLE_RATE_PAIRS:
            rate[angle] -= end[angle_rate] - start[angle_rate]
    return rate


def identified_model(params: Params | None = None, *, n_steps: int = 1,
                     state_steps: np.ndarray = DEFAULT_STATE_STEPS,
                     input_step: float = DEFAULT_INPUT_STEP) -> LinearModel:
    """A, B of the PyBullet twin at upright, continuous time, paper's state order."""
    params = linear_plant(params or Params())
    actuator = Actuator(params)
    with Simulation(params) as sim:
        a = np.zeros((6, 6))
        b = np.zeros((6, 2))
        zero_u = np.zeros(2)
        for i in range(6):
            dx = np.zeros(6)
            dx[i] = state_steps[i]
            a[:, i] = (_rate(sim, actuator, dx, zero_u, n_steps)
                       - _rate(sim, actuator, -dx, zero_u, n_steps)) / (2 * state_steps[i])
        for j in range(2):
            du = np.zeros(2)
            du[j] = input_step
            b[:, j] = (_rate(sim, actuator, np.zeros(6), du, n_steps)
                       - _rate(sim, actuator, np.zeros(6), -du, n_steps)) / (2 * input_step)
    return LinearModel("identified", a, b, notes=f"PyBullet finite differences, {n_steps} step(s)")
