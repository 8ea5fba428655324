"""The actuator (duty low-pass, motor law, gearbox) against its defining equations.

Expected values: the motor law of eqs. 15–16 and the eq. 1 low-pass written out in the
test from the parameters (Table I), and the pieces the actuator is made of; tolerances
are exact equality where the same floating-point operations are done, and a relative
1e-12 where the test computes the same quantity in another order.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.motor import Actuator, DutyFilter, motor_torque
from twin.params import Params
from twin.simulation import Simulation

P = Params()


def test_motor_law_back_emf_limit_and_friction() -> None:
    m = P.motor_rw
    # below the limit: Kt/R (V d - Ke w) - Bv w
    d, w = 0.1, 3.0
    expected = m.torque_constant / m.resistance * (12.0 * d - m.emf_constant * w) \
        - m.viscous_friction * w
    assert motor_torque(m, d, w, 12.0) == pytest.approx(expected, rel=1e-12)
    # at stall and full duty the electrical torque (6.8 N m) is held to the 6 N m limit
    assert motor_torque(m, 1.0, 0.0, 12.0) == m.max_torque
    # duties beyond the bridge's range saturate
    assert motor_torque(m, 3.0, 0.0, 12.0) == motor_torque(m, 1.0, 0.0, 12.0)


def test_duty_filter_is_the_exact_zoh_of_eq_1() -> None:
    # a/(s+a) under a held unit step: y(t) = 1 - e^{-a t} at every step
    dt = P.timing.physics_dt
    f = DutyFilter(P.motor_rw.lpf_cutoff, dt)
    out = [f(1.0) for _ in range(100)]
    t = dt * np.arange(1, 101)
    np.testing.assert_allclose(out, 1.0 - np.exp(-P.motor_rw.lpf_cutoff * t), rtol=1e-12)
    assert DutyFilter(0.0, dt)(0.37) == 0.37  # a = 0 passes


def test_actuator_applies_filtered_motor_law_at_the_joint_speeds() -> None:
    # Rigid gearboxes: each physics step's motor torques are motor_torque of the
    # low-passed duty at the joints' present speeds, the same operations as the pieces.
    actuator = Actuator(P)
    lpf = DutyFilter(P.motor_rw.lpf_cutoff, P.timing.physics_dt)
    with Simulation(P) as sim:
        sim.reset(np.array([0.0, 0.02, 0.0, 0.0, -0.02, 0.0]))
        actuator.reset(sim.joint_state())
        for k in range(300):
            duty = (math.sin(0.05 * k), -0.5 * math.cos(0.03 * k))
            joints = sim.joint_state()
            expected = (motor_torque(P.motor_rw, lpf(duty[0]), joints.rw_speed, 11.1),
                        motor_torque(P.motor_wheel, duty[1], joints.wheel_speed, 11.1))
            assert actuator.apply(sim, *duty, 11.1) == expected
            sim.step()
        assert abs(sim.joint_state().rw_speed) > 1.0  # the torques did turn the wheel


def test_held_duty_response_is_what_apply_steps() -> None:
    # The offline response (plant replay's filter start, the lag estimator's duty side)
    # equals the filter outputs the actuator computes step by step, bit for bit.
    params = P.replace({"motor_wheel.lpf_cutoff": 45.0})
    actuator = Actuator(params)
    duties = np.random.default_rng(0).uniform(-1.0, 1.0, (30, 2))
    response = actuator.held_duty_response(duties)
    assert response.shape == (30 * params.timing.substeps, 2)
    stepped = []
    with Simulation(params) as sim:
        sim.reset()
        actuator.reset()
        for d_rw, d_wheel in np.repeat(duties, params.timing.substeps, axis=0).tolist():
            actuator.apply(sim, d_rw, d_wheel, 12.0)
            stepped.append((actuator.filters[0].y, actuator.filters[1].y))
    assert np.array_equal(response, np.array(stepped))


def test_backlash_rotor_carries_the_motor_inside_the_band() -> None:
    # With a 2 deg band, a motor torque from rest first spins the motor's own rotor: the
    # encoder (on the motor) moves ahead of the joint, which the mesh has not reached.
    params = P.replace({"actuation.backlash_rw_deg": 2.0})
    actuator = Actuator(params)
    with Simulation(params) as sim:
        sim.reset()
        actuator.reset(sim.joint_state())
        actuator.apply(sim, 1.0, 0.0, 12.0)
        sim.step()
        rotor, _ = actuator.motor_angles(sim.joint_state())
        assert rotor > sim.joint_state().rw_angle
        assert actuator.motor_speeds(sim.joint_state())[0] > 0.0
