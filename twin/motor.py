"""The two geared DC motors between the duties and the joints, one physics step at a time.

Per motor and physics step, in this order (the paper's eqs. 1, 15 and 16):

1. **Duty low-pass** (eq. 1), ``G_lpf = a/(s+a)``, discretized exactly (zero-order hold)
   at the physics step: the reaction wheel's ``a = 30 rad/s`` protects its gearbox from
   torque reversals; the travel wheel's duty passes (``a = 0``).
2. **Motor law** at the motor's speed ω (its output shaft relative to the body) [rad/s]::

       tau = clip(Kt/R (V clip(duty, -1, 1) - Ke omega), -tau_max, tau_max) - Bv omega

   with V the H-bridge supply [V]: back-EMF, the gearbox's torque limit on the electrical
   torque, and viscous friction.
3. **Gearbox**: rigid (the joint gets the motor torque, the stator's reaction acts on the
   body through the joint), or with a backlash band (``params.actuation``,
   :class:`twin.actuation.BacklashTransmission`): the motor then turns a rotor of its own,
   the joint gets the mesh torque, and the rest of the motor torque (spinning up the
   rotor) reacts on the body directly.

:class:`Actuator` is the one implementation of this chain. The closed loop
(:mod:`twin.loop`), plant replay and the fit through it (``telemetry.replay.plant``), the
identified model (:mod:`twin.identify`) and the lag estimator (``telemetry.replay.align``)
all use it; :class:`MotorLaw` is its motor law, which the analytic model
(:mod:`twin.model`) shares through :func:`motor_torque`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from twin.actuation import BacklashTransmission
from twin.params import Motor, Params

if TYPE_CHECKING:  # the analytic model imports the motor law without PyBullet
    from twin.sensor_params import Actuation
    from twin.simulation import JointState, Simulation


def clip(x: float, limit: float) -> float:
    """``x`` clipped to [-limit, limit]; a NaN gives ``-limit``.

    The value of ``min(limit, max(-limit, x))``, NaN included, in two comparisons (the
    built-ins' calls cost the closed loop ~8 % of its speed at 2 kHz of motor laws).
    """
    x = x if x > -limit else -limit
    return x if x < limit else limit


class MotorLaw:
    """The motor law of eqs. 15–16 for one motor (module docstring, step 2).

    Parameters
    ----------
    motor
        Its constants (Table I).
    """

    __slots__ = ("emf", "friction", "gain", "limit")

    def __init__(self, motor: Motor) -> None:
        self.gain = motor.torque_constant / motor.resistance
        """Kt/R [N m/V]."""
        self.emf = motor.emf_constant
        """Ke [V s/rad]."""
        self.limit = motor.max_torque
        """Gearbox limit on the electrical torque [N m]."""
        self.friction = motor.viscous_friction
        """Bv [N m s/rad]."""

    def torque(self, duty: float, omega: float, voltage: float) -> float:
        """Net torque at the gearbox shaft [N m]: electrical torque (limited) minus friction.

        ``duty`` is the PWM duty after the low-pass (saturated to [-1, 1] here), ``omega``
        the motor speed (output shaft relative to the body) [rad/s], ``voltage`` the
        supply [V].
        """
        electrical = self.gain * (voltage * clip(duty, 1.0) - self.emf * omega)
        return clip(electrical, self.limit) - self.friction * omega


def motor_torque(motor: Motor, duty: float, omega: float, voltage: float | None = None) -> float:
    """:meth:`MotorLaw.torque` of ``motor`` at one operating point [N m].

    ``voltage`` defaults to ``motor.supply_voltage`` [V].
    """
    v = motor.supply_voltage if voltage is None else voltage
    return MotorLaw(motor).torque(duty, omega, v)


class DutyFilter:
    """First-order low-pass ``a/(s+a)`` on a duty command, exact ZOH at step ``dt`` [s].

    ``y[k+1] = e^{-a dt} y[k] + (1 - e^{-a dt}) u[k]``; ``a = 0`` passes the command through.
    """

    def __init__(self, cutoff_rad_s: float, dt: float) -> None:
        self.cutoff = cutoff_rad_s
        """Corner frequency a [rad/s]."""
        self.dt = dt
        self.passthrough = cutoff_rad_s == 0.0
        self.alpha = 0.0 if self.passthrough else math.exp(-cutoff_rad_s * dt)
        self.y = 0.0

    def reset(self, value: float = 0.0) -> None:
        """Set the filter's output (and state) to ``value``."""
        self.y = value

    def __call__(self, u: float) -> float:
        """Advance one step with input ``u`` and return the new output."""
        if self.passthrough:
            self.y = u
        else:
            self.y = self.alpha * self.y + (1.0 - self.alpha) * u
        return self.y


def _backlash(actuation: Actuation, band_deg: float) -> BacklashTransmission | None:
    """The backlash transmission of a gearbox with a ``band_deg`` band, None if 0."""
    if band_deg <= 0.0:
        return None
    return BacklashTransmission(math.radians(band_deg), actuation.rotor_inertia,
                                actuation.backlash_stiffness, actuation.backlash_damping)


class Actuator:
    """Both motors: duty low-pass, motor law and gearbox, stepped at the physics rate.

    Index 0 is the reaction wheel, 1 the travel wheel (the module docstring gives the
    chain). Each physics step is one :meth:`apply` (it sets the joint torques of the
    next ``Simulation.step``); the state carried from step to step is the low-passes'
    outputs and, with backlash, the motor rotors' angles and speeds.

    Parameters
    ----------
    params
        ``motor_rw``, ``motor_wheel``, ``timing.physics_dt`` and the backlash entries of
        ``actuation``.
    """

    def __init__(self, params: Params) -> None:
        dt = params.timing.physics_dt
        a = params.actuation
        self.dt = dt
        """Physics step [s]."""
        self.substeps = params.timing.substeps
        """Physics steps per control period."""
        self.laws = (MotorLaw(params.motor_rw), MotorLaw(params.motor_wheel))
        self.filters = (DutyFilter(params.motor_rw.lpf_cutoff, dt),
                        DutyFilter(params.motor_wheel.lpf_cutoff, dt))
        self.gearboxes = (_backlash(a, a.backlash_rw_deg), _backlash(a, a.backlash_wheel_deg))
        """Each motor's backlash transmission, or None for a rigid gearbox."""
        self.has_backlash = any(g is not None for g in self.gearboxes)
        """True when either gearbox has a backlash band."""
        self.speeds = (0.0, 0.0)
        """The motor speeds [rad/s] of the last :meth:`apply` (what the motors draw
        current at)."""

    def reset(self, joints: JointState | None = None,
              filtered: tuple[float, float] = (0.0, 0.0)) -> None:
        """Low-pass outputs to ``filtered``; rotors centred on the joints, moving with them.

        ``joints`` (default: at rest at angle 0) matters only with backlash.
        """
        for f, y in zip(self.filters, filtered, strict=True):
            f.reset(y)
        angles = (0.0, 0.0) if joints is None else (joints.rw_angle, joints.wheel_angle)
        speeds = (0.0, 0.0) if joints is None else (joints.rw_speed, joints.wheel_speed)
        for gearbox, angle, speed in zip(self.gearboxes, angles, speeds, strict=True):
            if gearbox is not None:
                gearbox.reset(angle, speed)

    def motor_speeds(self, joints: JointState) -> tuple[float, float]:
        """Speeds [rad/s] the motors turn at: their rotors' with backlash, else the joints'."""
        rw, wheel = self.gearboxes
        return (joints.rw_speed if rw is None else rw.speed,
                joints.wheel_speed if wheel is None else wheel.speed)

    def motor_angles(self, joints: JointState | tuple[float, float]) -> tuple[float, float]:
        """Angles [rad] the encoders (on the motors) read, from the joint angles
        (a :class:`JointState` or the pair ``(rw, wheel)``)."""
        q_rw, q_wheel = joints[0], joints[1]
        rw, wheel = self.gearboxes
        return (q_rw if rw is None else rw.angle, q_wheel if wheel is None else wheel.angle)

    def apply(self, sim: Simulation, duty_rw: float, duty_wheel: float, voltage: float,
              joints: JointState | None = None) -> tuple[float, float]:
        """One physics step of both motors: set ``sim``'s torques for its next step.

        Parameters
        ----------
        sim
            The world; the joint state the motors need is read from it unless ``joints``
            gives it (the caller has just read it).
        duty_rw, duty_wheel
            Duties held over this step, before the low-passes, in [-1, 1].
        voltage
            H-bridge supply [V].
        joints
            The joints' present state, if the caller has it.

        Returns
        -------
        tuple of float
            The motor torques (reaction wheel, travel wheel) [N m]; :attr:`speeds` holds
            the motor speeds they were computed at.
        """
        if self.has_backlash:  # the rotors' speeds; the gearboxes need the joint angles too
            joints = sim.joint_state() if joints is None else joints
            self.speeds = self.motor_speeds(joints)
        else:
            self.speeds = (sim.joint_speeds() if joints is None
                           else (joints.rw_speed, joints.wheel_speed))
        speed_rw, speed_wheel = self.speeds
        filter_rw, filter_wheel = self.filters
        law_rw, law_wheel = self.laws
        tau_rw = law_rw.torque(filter_rw(duty_rw), speed_rw, voltage)
        tau_wheel = law_wheel.torque(filter_wheel(duty_wheel), speed_wheel, voltage)
        if self.has_backlash:
            self._apply_through_gearboxes(sim, (tau_rw, tau_wheel), joints)
        else:
            sim.apply_joint_torques(tau_rw, tau_wheel)
        return tau_rw, tau_wheel

    def _apply_through_gearboxes(self, sim: Simulation, motor: tuple[float, float],
                                 joints: JointState) -> None:
        """Motor torques through the backlash gearboxes; what the mesh does not pass to
        the joint (the rotor's own acceleration) reacts on the body about the joint's axis
        (the body's x axis for the reaction wheel, its y axis for the travel wheel)."""
        angles = (joints.rw_angle, joints.wheel_angle)
        speeds = (joints.rw_speed, joints.wheel_speed)
        joint = [0.0, 0.0]
        for j, gearbox in enumerate(self.gearboxes):
            joint[j] = motor[j] if gearbox is None else gearbox.step(
                motor[j], angles[j], speeds[j], self.dt)
            if joint[j] != motor[j]:
                axis = sim.body_kinematics().rotation[:, j]
                sim.apply_body_torque(-(motor[j] - joint[j]) * axis)
        sim.apply_joint_torques(joint[0], joint[1])

    def held_duty_response(self, duties: np.ndarray) -> np.ndarray:
        """The duty each motor law sees at every physics step, from rest.

        ``duties`` (N, 2) are held for one control period each (zero-order hold, as the
        loop holds them); the result (N · substeps, 2) is the low-passes' output at each
        physics step, stepped as :meth:`apply` steps them (clipping to [-1, 1] happens in
        the motor law, after the filter). Row ``k · substeps − 1`` is the filters' state
        at the start of control period ``k``. The actuator's own filter state is left as
        it was.
        """
        duties = np.asarray(duties, dtype=float).reshape(-1, 2)
        held = np.repeat(duties, self.substeps, axis=0)
        out = np.empty_like(held)
        for j, f in enumerate(self.filters):
            offline = DutyFilter(f.cutoff, f.dt)
            out[:, j] = [offline(u) for u in held[:, j].tolist()]
        return out
