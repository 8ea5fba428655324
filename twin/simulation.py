"""The PyBullet world: the unicycle on a floor, its true state, joint torques, one step.

This module knows physics only. It exposes the *true* state; sensors turn it into
readings elsewhere, and the estimator and controller never see it.

PyBullet pitfalls handled here (each has a test in ``tests/test_simulation.py``):

* inertia tensors come from the URDF (``URDF_USE_INERTIA_FROM_FILE``), not from the
  collision shapes;
* the default linear and angular damping (0.04) is set to 0 on every link: the only
  friction is the motors' B_v, applied with the motor torque;
* the default velocity motors that hold every revolute joint are disabled before torque
  control, and torques are re-applied at every step (they last for one step only);
* the wheel is an implicit cylinder with collision margin r: a convex rim (see
  :mod:`twin.urdf`); contact friction and restitution come from ``params.contact``.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from twin.quiet import c_output_silenced

with c_output_silenced():
    import pybullet
    from pybullet_utils import bullet_client

import contextlib
import threading

from twin import kinematics
from twin.params import Params
from twin.urdf import (
    BODY_LINK,
    REACTION_WHEEL_JOINT,
    WHEEL_JOINT,
    WHEEL_LINK,
    write_urdf,
)


class SimulationError(RuntimeError):
    """The simulation cannot go on (for example a non-finite state)."""


class DisplayError(RuntimeError):
    """PyBullet's window (``gui=True``) cannot open here."""


def display_problem() -> str | None:
    """Why PyBullet's window could not open on this machine, or None if it may.

    PyBullet's GUI connection ends the whole process (exit status 1, a message on the C
    stderr) when it finds no X server, so the check comes first. Linux only: PyBullet
    draws through X11 there; other systems are left to PyBullet.
    """
    if not sys.platform.startswith("linux"):
        return None
    display = os.environ.get("DISPLAY", "")
    if not display:
        return "no X display (DISPLAY is not set)"
    host, _, screen = display.rpartition(":")
    number = screen.split(".")[0]
    if host in ("", "unix") and not Path(f"/tmp/.X11-unix/X{number}").exists():
        return f"no X server on display {display}"
    return None


@dataclass(frozen=True, slots=True)
class BodyKinematics:
    """The body's true pose and motion in world axes (SI units).

    ``position`` and ``velocity`` are those of the body link's frame origin, on the
    travel-wheel axle; ``rotation`` is world-from-body; ``omega`` is the angular
    velocity in world axes [rad/s].
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    com_position: np.ndarray
    com_velocity: np.ndarray


class BodyMotion(NamedTuple):
    """One read of the body link in Python floats (the control loop's form of
    :class:`BodyKinematics`; see :mod:`twin.kinematics` for the layout)."""

    rotation: tuple[float, ...]
    """World-from-body rotation, its 9 entries row by row."""
    omega: tuple[float, float, float]
    """Angular velocity in world axes [rad/s]."""
    com_velocity: tuple[float, float, float]
    """Velocity of the body's centre of mass in world axes [m/s]."""
    com_position: tuple[float, float, float]
    """Position of the body's centre of mass in world axes [m]."""


class JointState(NamedTuple):
    """Both joints relative to the body, wheel sign as in the paper (see :mod:`twin.urdf`)."""

    rw_angle: float
    wheel_angle: float
    rw_speed: float
    wheel_speed: float


class Simulation:
    """The unicycle twin in a PyBullet physics client of its own (DIRECT by default)."""

    def __init__(self, params: Params | None = None, *, gui: bool = False) -> None:
        self.params = params or Params()
        p = self.params
        if gui and (problem := display_problem()) is not None:
            raise DisplayError(f"--gui needs a display: {problem}; run without --gui")
        mode = pybullet.GUI if gui else pybullet.DIRECT
        with c_output_silenced():
            self.client = bullet_client.BulletClient(connection_mode=mode)
        c = self.client
        # the window would draw every body's creation and every settling step (seconds)
        c.configureDebugVisualizer(pybullet.COV_ENABLE_RENDERING, 0)
        c.resetSimulation()
        c.setGravity(0.0, 0.0, -p.robot.gravity)
        c.setTimeStep(p.timing.physics_dt)
        c.setPhysicsEngineParameter(
            numSolverIterations=p.timing.solver_iterations,
            deterministicOverlappingPairs=1,
        )
        self.plane = c.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=c.createCollisionShape(pybullet.GEOM_PLANE)
        )
        self.robot = self._load_robot()
        self.joints: dict[str, int] = {}
        self.links: dict[str, int] = {WHEEL_LINK: -1}
        for j in range(c.getNumJoints(self.robot)):
            info = c.getJointInfo(self.robot, j)
            self.joints[info[1].decode()] = j
            self.links[info[12].decode()] = j
        for name in (WHEEL_JOINT, REACTION_WHEEL_JOINT):
            if name not in self.joints:
                raise SimulationError(f"URDF has no joint named {name!r}")
        self._joint_ids = [self.joints[REACTION_WHEEL_JOINT], self.joints[WHEEL_JOINT]]
        self._body = self.links[BODY_LINK]
        self._configure_dynamics()
        # Hot-path calls bound to this client directly: BulletClient's attribute lookup
        # wraps every call in a new partial, which costs as much as a physics step.
        cid = c._client
        self._step_simulation = functools.partial(pybullet.stepSimulation, physicsClientId=cid)
        self._get_joint_states = functools.partial(
            pybullet.getJointStates, self.robot, self._joint_ids, physicsClientId=cid)
        self._set_torques = functools.partial(
            pybullet.setJointMotorControlArray, self.robot, self._joint_ids,
            pybullet.TORQUE_CONTROL, physicsClientId=cid)
        self._get_body_state = functools.partial(
            pybullet.getLinkState, self.robot, self._body, computeLinkVelocity=1,
            computeForwardKinematics=1, physicsClientId=cid)
        self._com_offset_body = (0.0, 0.0, p.robot.body_com_height)
        """Body-link origin (axle) to body CoM in body axes [m]."""
        self.step_count = 0
        self.contact_depth = 0.0
        self.contact_depth = self._static_contact_depth()
        self._built_state = c.saveState()
        """PyBullet's in-memory snapshot of the world as built (see :meth:`restore_built`)."""
        c.configureDebugVisualizer(pybullet.COV_ENABLE_RENDERING, 1)

    def _load_robot(self) -> int:
        """Load the robot of :attr:`params` (its URDF, written to a temporary folder)."""
        with tempfile.TemporaryDirectory(prefix="unicycle-twin-") as tmp:
            urdf = write_urdf(Path(tmp) / "unicycle.urdf", self.params)
            return self.client.loadURDF(
                str(urdf),
                basePosition=[0.0, 0.0, 1.0],
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER,
            )

    def add_robot(self) -> int:
        """Load a second robot of the same parameters into this world, for showing only
        (the ghost of ``telemetry replay --gui``); its body id.

        It has the joints of :attr:`robot` at the same indices (the same URDF) and is
        posed by :meth:`reset` with ``body=``. Its dynamics are PyBullet's defaults and
        it is not in the snapshot :meth:`restore_built` goes back to: a world with it is
        posed, never stepped.
        """
        return self._load_robot()

    def _configure_dynamics(self) -> None:
        c, p = self.client, self.params
        for link in self.links.values():
            c.changeDynamics(
                self.robot,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                maxJointVelocity=1.0e4,
                activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING,
            )
        # Bullet multiplies the two bodies' friction and restitution: the floor is 1.
        c.changeDynamics(self.plane, -1, lateralFriction=1.0, restitution=1.0,
                         rollingFriction=0.0, spinningFriction=0.0)
        c.changeDynamics(
            self.robot,
            self.links[WHEEL_LINK],
            lateralFriction=p.contact.lateral_friction,
            rollingFriction=p.contact.rolling_friction,
            spinningFriction=p.contact.spinning_friction,
            restitution=p.contact.restitution,
            collisionMargin=p.robot.rim_radius,
        )
        # Disable the default velocity motors so TORQUE_CONTROL acts alone.
        c.setJointMotorControlArray(
            self.robot, self._joint_ids, pybullet.VELOCITY_CONTROL, forces=[0.0, 0.0]
        )

    def _static_contact_depth(self, steps: int = 200) -> float:
        """Penetration [m] of the rim into the floor when the upright robot rests.

        Contact is soft: at zero penetration PyBullet applies no contact force in the
        first step after a reset, so the robot would fall freely for 1 ms. Placing it at
        its static depth (measured once here, ~10 µm) makes the first step load the
        contact with exactly the robot's weight.
        """
        self.reset()
        for _ in range(steps):
            self.apply_joint_torques(0.0, 0.0)
            self.step()
        points = self.client.getContactPoints(self.robot, self.plane)
        if not points:
            raise SimulationError("the resting robot does not touch the floor")
        return max(0.0, -min(pt[8] for pt in points))

    # --- state --------------------------------------------------------------------
    @property
    def time_us(self) -> int:
        """Simulated time since the last reset [µs]."""
        return self.step_count * self.params.timing.physics_dt_us

    def reset(self, state: np.ndarray | None = None, *, yaw: float = 0.0,
              joint_angles: tuple[float, float] = (0.0, 0.0), body: int | None = None) -> None:
        """Place the robot on the floor at the paper's state ``x = [θ̇r, φ, φ̇, θ̇w, ψ, ψ̇]``.

        The rim touches the floor at the origin at its static contact depth (see
        :meth:`_static_contact_depth`), the body has roll
        φ and pitch ψ, and velocities follow from rolling without slip at the contact.
        ``body``: a robot of :meth:`add_robot` to place instead (the step count stays).
        """
        x = np.zeros(6) if state is None else np.asarray(state, dtype=float)
        rb = self.params.robot
        rw_speed, roll, roll_rate, wheel_speed, pitch, pitch_rate = x
        rot = kinematics.body_rotation(roll, pitch, yaw)
        heading = kinematics.rot_z(yaw)
        # Rim centre of curvature r above the contact; the axle (R_w − r) further, in the
        # wheel plane, along (0, −sin φ, cos φ) in heading axes.
        contact = np.array([0.0, 0.0, -self.contact_depth])
        up_in_plane = heading @ np.array([0.0, -math.sin(roll), math.cos(roll)])
        axle = contact + np.array([0.0, 0.0, rb.rim_radius]) + (rb.wheel_radius - rb.rim_radius) \
            * up_in_plane
        omega = kinematics.rate_basis(roll, yaw) @ np.array([0.0, roll_rate, pitch_rate])
        axle_dir = rot[:, 1]
        wheel_rel = wheel_speed - pitch_rate
        omega_wheel = omega + wheel_rel * axle_dir
        v_axle = kinematics.cross3(omega_wheel, axle - contact)
        wheel_rot = rot @ kinematics.rot_y(joint_angles[1])
        c = self.client
        robot = self.robot if body is None else body
        c.resetBasePositionAndOrientation(
            robot, axle.tolist(), kinematics.quaternion_from_rotation(wheel_rot)
        )
        c.resetBaseVelocity(robot, v_axle.tolist(), omega_wheel.tolist())
        c.resetJointState(robot, self.joints[REACTION_WHEEL_JOINT], joint_angles[0], rw_speed)
        c.resetJointState(robot, self.joints[WHEEL_JOINT], -joint_angles[1], -wheel_rel)
        c.setJointMotorControlArray(
            robot, self._joint_ids, pybullet.VELOCITY_CONTROL, forces=[0.0, 0.0]
        )
        if body is None:
            self.step_count = 0

    def body_motion(self) -> BodyMotion:
        """The body's true orientation and motion, one PyBullet read, in floats."""
        st = self._get_body_state()
        return BodyMotion(kinematics.rotation_rows(st[1]), st[7], st[6], st[0])

    def body_kinematics(self) -> BodyKinematics:
        """The body's true pose and motion (world axes)."""
        body = self.body_motion()
        com_offset = kinematics.rotate(body.rotation, self._com_offset_body)
        return BodyKinematics(
            position=np.subtract(body.com_position, com_offset),
            rotation=np.array(body.rotation).reshape(3, 3),
            velocity=np.subtract(body.com_velocity, kinematics.cross(body.omega, com_offset)),
            omega=np.array(body.omega),
            com_position=np.array(body.com_position),
            com_velocity=np.array(body.com_velocity),
        )

    def joint_state(self) -> JointState:
        """Both joints' angles [rad] and speeds [rad/s] relative to the body, one read."""
        (q_rw, w_rw, _, _), (q_wheel, w_wheel, _, _) = self._get_joint_states()
        return JointState(q_rw, -q_wheel, w_rw, -w_wheel)

    def joint_speeds(self) -> tuple[float, float]:
        """(reaction wheel, travel wheel) joint speeds relative to the body [rad/s]."""
        s = self._get_joint_states()
        return s[0][1], -s[1][1]

    def joint_angles(self) -> tuple[float, float]:
        """(reaction wheel, travel wheel) joint angles relative to the body [rad]."""
        s = self._get_joint_states()
        return s[0][0], -s[1][0]

    def true_state(self, body: BodyMotion | None = None,
                   joints: JointState | None = None) -> np.ndarray:
        """The paper's state ``[θ̇r, φ, φ̇, θ̇w, ψ, ψ̇]`` (θ̇w = wheel joint speed + ψ̇).

        ``body`` and ``joints`` are :meth:`body_motion` and :meth:`joint_state` if the
        caller already has them for the present step (they are read otherwise).

        Raises
        ------
        SimulationError
            The physics produced a non-finite value.
        """
        return np.array(self.true_state_values(body, joints))

    def true_state_values(self, body: BodyMotion | None = None,
                          joints: JointState | None = None) -> list[float]:
        """:meth:`true_state` as a list of floats."""
        if body is None:
            body = self.body_motion()
        if joints is None:
            joints = self.joint_state()
        roll, pitch, yaw = kinematics.euler_from_rows(body.rotation)
        roll_rate, pitch_rate, _ = kinematics.euler_rates(body.omega, roll, yaw)
        values = [joints.rw_speed, roll, roll_rate, joints.wheel_speed + pitch_rate, pitch,
                  pitch_rate]
        if not all(map(math.isfinite, values)):
            raise SimulationError(
                f"non-finite state at t = {self.time_us / 1e6:.3f} s: {values}"
            )
        return values

    # --- actuation ------------------------------------------------------------------
    def apply_joint_torques(self, tau_rw: float, tau_wheel: float) -> None:
        """Torques on the reaction wheel and travel wheel joints for the next step [N m]."""
        self._set_torques(forces=(tau_rw, -tau_wheel))

    def apply_body_force(self, force_world: np.ndarray, point_body: np.ndarray) -> None:
        """An external force [N] at a point of the body (body axes, from the axle) for one step."""
        kin = self.body_kinematics()
        point_world = kin.position + kin.rotation @ np.asarray(point_body, dtype=float)
        self.client.applyExternalForce(self.robot, self._body, list(map(float, force_world)),
                                       point_world.tolist(), pybullet.WORLD_FRAME)

    def apply_body_torque(self, torque_world: np.ndarray) -> None:
        """An external torque on the body [N m], world axes, for one step."""
        self.client.applyExternalTorque(self.robot, self._body, list(map(float, torque_world)),
                                        pybullet.WORLD_FRAME)

    def step(self) -> None:
        """Advance the physics by one step (``params.timing.physics_dt_us``)."""
        self._step_simulation()
        self.step_count += 1

    def restore_built(self) -> None:
        """Back to the world as it was at the end of construction, contact cache included.

        PyBullet's ``restoreState`` brings back every body's state and the contact points
        the solver warm-starts from, so what follows is what a new simulation would do.
        """
        self.client.restoreState(self._built_state)
        self.step_count = 0

    def close(self) -> None:
        """Disconnect the physics client."""
        with contextlib.suppress(pybullet.error):
            self.client.disconnect()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def body_point_velocity(body: BodyMotion,
                        r_from_com: tuple[float, float, float]) -> tuple[float, float, float]:
    """World velocity [m/s] of a body point ``r_from_com`` [m] from the CoM (body axes):
    ``v = v_com + ω × R r``."""
    v = body.com_velocity
    d = kinematics.cross(body.omega, kinematics.rotate(body.rotation, r_from_com))
    return (v[0] + d[0], v[1] + d[1], v[2] + d[2])


class SimulationPool:
    """Built headless worlds, kept open for the next run with the same world.

    Opening a PyBullet client and building the robot costs ~25 ms, as much as stepping
    1–2 s of simulated time. A caller that makes runs one after another (a study's
    worker, a benchmark) creates a pool and passes it to each run
    (``twin.loop.ClosedLoop(..., pool=pool)``); nothing is pooled unless a caller does.
    A released simulation is restored to its just-built state
    (:meth:`Simulation.restore_built`), so a run on a reused one logs the same bytes as on
    a new one (``tests/test_loop_sensors.py``). The world is what :class:`Simulation`
    reads: ``params.robot``, ``params.contact`` and ``params.timing``
    (:meth:`world`); at most ``size`` are kept, the oldest closed first. :meth:`close`
    (or leaving a ``with`` block) closes them all.
    """

    def __init__(self, size: int = 2) -> None:
        self.size = size
        self._free: list[tuple[tuple[object, ...], Simulation]] = []
        self._lock = threading.Lock()  # a Dask worker may run loops on several threads

    @staticmethod
    def world(params: Params) -> tuple[object, ...]:
        """The parameter sections that make two simulations the same world."""
        return (params.robot, params.contact, params.timing)

    def acquire(self, params: Params) -> Simulation:
        """A simulation of ``params``' world: a pooled one if any, else a new one.

        A pooled simulation keeps the ``params`` it was built with: the same world; what
        else a run needs (motors, sensors, …) the run takes from its own parameters.
        """
        key = self.world(params)
        with self._lock:
            for i, (k, sim) in enumerate(self._free):
                if k == key:
                    del self._free[i]
                    return sim
        return Simulation(params)

    def release(self, sim: Simulation) -> None:
        """Take ``sim`` back for reuse (restored to its built state)."""
        sim.restore_built()
        with self._lock:
            self._free.append((self.world(sim.params), sim))
            excess = max(0, len(self._free) - self.size)
            evicted = self._free[:excess]
            del self._free[:excess]
        for _, old in evicted:
            old.close()

    def close(self) -> None:
        """Close every pooled simulation."""
        with self._lock:
            free, self._free = self._free, []
        for _, sim in free:
            sim.close()

    def __enter__(self) -> SimulationPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
