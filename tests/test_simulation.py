"""PyBullet pitfalls that silently change the physics (docs/paper-check.md), each tested."""

import math

import numpy as np
import pytest

from twin.params import Params
from twin.simulation import Simulation, SimulationError
from twin.urdf import REACTION_WHEEL_JOINT, WHEEL_LINK


@pytest.fixture()
def sim():
    s = Simulation(Params())
    yield s
    s.close()


def _float_in_space(sim: Simulation) -> None:
    """No gravity, lifted off the floor: a free rigid system."""
    sim.client.setGravity(0, 0, 0)
    sim.reset()
    c = sim.client
    pos, orn = c.getBasePositionAndOrientation(sim.robot)
    c.resetBasePositionAndOrientation(sim.robot, [pos[0], pos[1], pos[2] + 1.0], orn)


def _absolute_rw_spin(sim: Simulation) -> float:
    kin = sim.body_kinematics()
    return float(kin.omega @ kin.rotation[:, 0] + sim.joint_speeds()[0])


def test_inertia_comes_from_the_urdf_not_the_collision_shapes(sim):
    # Without URDF_USE_INERTIA_FROM_FILE PyBullet would compute the wheel's inertia from
    # its 1 cm collision cylinder (about M R^2/2 = 7.6e-4 about the axle, not 7.7e-4, and
    # M(3R^2 + h^2)/12 = 3.8e-4 about a diameter) and give the body a box's inertia.
    body = sim.client.getDynamicsInfo(sim.robot, sim.links["body"])[2]
    np.testing.assert_allclose(body, (sim.params.robot.body_roll_inertia,
                                      sim.params.robot.body_pitch_inertia,
                                      sim.params.robot.body_yaw_inertia), rtol=1e-12)


def test_no_default_damping_and_no_holding_motor(sim):
    # A free reaction wheel spinning with zero joint torque keeps its absolute spin
    # (Euler's equation of a symmetric rotor about its axis). The default 0.04 angular
    # damping, or the default velocity motor, would slow it.
    _float_in_space(sim)
    c = sim.client
    c.resetJointState(sim.robot, sim.joints[REACTION_WHEEL_JOINT], 0.0, 20.0)
    spin0 = _absolute_rw_spin(sim)
    for _ in range(1000):
        sim.apply_joint_torques(0.0, 0.0)
        sim.step()
    assert _absolute_rw_spin(sim) == pytest.approx(spin0, rel=1e-6)
    assert sim.joint_speeds()[0] != 0.0


def test_torque_control_lasts_one_step_only(sim):
    # PyBullet forgets TORQUE_CONTROL forces after one stepSimulation: the loop re-applies.
    _float_in_space(sim)
    sim.apply_joint_torques(0.5, 0.0)
    sim.step()
    after_one = sim.joint_speeds()[0]
    sim.step()  # no torque applied this step
    after_two = sim.joint_speeds()[0]
    assert after_one > 1e-3
    assert after_two == pytest.approx(after_one, rel=1e-9)


def test_first_step_after_reset_carries_the_weight(sim):
    # Soft contact: the robot is placed at its static depth, so the first step's contact
    # force equals the weight (at zero depth PyBullet applies none and the robot drops).
    sim.reset()
    sim.apply_joint_torques(0.0, 0.0)
    sim.step()
    weight = sim.params.robot.total_mass * sim.params.robot.gravity
    normal = sum(pt[9] for pt in sim.client.getContactPoints(sim.robot, sim.plane))
    assert normal == pytest.approx(weight, rel=1e-3)
    assert 0.0 < sim.contact_depth < 1e-4  # tens of micrometres at most


@pytest.mark.parametrize("rim", [0.002, 0.01])
def test_convex_rim_touches_in_a_point_that_rolls_sideways(rim):
    # A disk of radius R - r swept by a sphere r: tilted by φ about the contact, the axle
    # moves sideways by -(R - r) sin φ from the contact; a knife edge would give -R sin φ
    # and a flat cylinder would touch along a line (two points at its edges).
    s = Simulation(Params().replace({"robot.rim_radius": rim}))
    try:
        rb = s.params.robot
        for roll in (-0.1, 0.05, 0.2):
            s.reset(np.array([0, roll, 0, 0, 0, 0]))
            s.client.performCollisionDetection()
            pts = s.client.getClosestPoints(s.robot, s.plane, 0.01,
                                            linkIndexA=s.links[WHEEL_LINK])
            assert len(pts) == 1
            contact = np.asarray(pts[0][5])
            axle = s.body_kinematics().position
            assert axle[1] - contact[1] == pytest.approx(
                -(rb.wheel_radius - rb.rim_radius) * math.sin(roll), abs=1e-6)
            assert axle[2] - contact[2] == pytest.approx(
                rb.rim_radius + (rb.wheel_radius - rb.rim_radius) * math.cos(roll), abs=1e-6)
    finally:
        s.close()


def test_reset_round_trips_the_state(sim):
    x = np.array([1.5, 0.03, -0.2, 2.0, -0.04, 0.3])
    sim.reset(x)
    np.testing.assert_allclose(sim.true_state(), x, atol=1e-9)


def test_non_finite_state_is_a_clear_error(sim):
    sim.reset()
    sim.apply_joint_torques(float("nan"), 0.0)
    sim.step()
    with pytest.raises(SimulationError, match="non-finite state"):
        sim.true_state()


def test_pool_keeps_at_most_its_size_and_only_matching_worlds():
    from twin.simulation import SimulationPool

    params = Params()
    other = params.replace({"contact.lateral_friction": 0.5})
    pool = SimulationPool(size=1)
    a, b = pool.acquire(params), pool.acquire(params)
    assert a is not b
    pool.release(a)
    pool.release(b)  # over the size: the oldest (a) is closed
    c = pool.acquire(other)
    assert c is not b  # another world never gets b
    assert pool.acquire(params) is b
    c.close()
    b.close()


def test_gui_without_a_display_is_one_clear_error_not_a_silent_exit(monkeypatch, tmp_path,
                                                                    capsys):
    # PyBullet's GUI connect exits the process (status 1, the code for "fell") when there
    # is no X server; the twin checks first and reports it as an input error (exit 2).
    import sys

    from twin.cli import EXIT_INPUT, run
    from twin.simulation import DisplayError, display_problem

    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux-only")
    monkeypatch.delenv("DISPLAY", raising=False)
    assert display_problem() == "no X display (DISPLAY is not set)"
    with pytest.raises(DisplayError, match="needs a display"):
        Simulation(Params(), gui=True)
    monkeypatch.setenv("DISPLAY", ":4711")  # no such local X server socket
    assert display_problem() == "no X server on display :4711"
    assert run(["simulate", "--gui", "--seconds", "0.1", "--out", str(tmp_path)]) == EXIT_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["twin: error: --gui needs a display: no X server on display :4711; "
                   "run without --gui"]
