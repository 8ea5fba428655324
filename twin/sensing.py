"""The sensor and actuator chain the closed loop calls: truth in, counts and torques out.

This glues the pure models together so the loop stays short:

* :func:`spawn_generators` gives every stochastic part its own stream from one run seed
  (``np.random.SeedSequence(seed).spawn``) in a fixed order of names, so adding a stream
  at the end never changes the existing ones;
* :class:`SensorSuite` turns the simulation's true motion into the raw readings (IMU
  counts, encoder counts) the firmware sees;
* :class:`ActuatorChain` turns the controller's duties into what reaches the H-bridges
  (delay, dead-zone, PWM steps) and gives their supply voltage (the battery); from there
  :class:`twin.motor.Actuator` turns duties into joint torques.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from twin import kinematics
from twin.actuation import (
    Battery,
    DelayLine,
    bridge_current,
    dead_zone,
    pwm_quantize,
)
from twin.encoders import encoder_count
from twin.imu import Mpu6050
from twin.params import Params

STREAMS: tuple[str, ...] = ("imu", "scenario", "reserved")
"""Random streams, in spawn order. Append only."""


def spawn_generators(seed: int) -> dict[str, np.random.Generator]:
    """One independent generator per name in :data:`STREAMS`, from ``SeedSequence(seed)``."""
    children = np.random.SeedSequence(seed).spawn(len(STREAMS))
    return {name: np.random.Generator(np.random.PCG64(s))
            for name, s in zip(STREAMS, children, strict=True)}


class Reading(NamedTuple):
    """Raw readings of one control step (a named tuple: made once per control step)."""

    imu: np.ndarray
    """(6,) ax, ay, az, gx, gy, gz [LSB]."""
    enc_rw: int
    enc_wheel: int


class SensorSuite:
    """IMU and both encoders.

    Parameters
    ----------
    params
        Run parameters; ``sensors="ideal"`` replaces the IMU and encoder sections by
        their error-free copies.
    rng
        The IMU's generator.
    """

    def __init__(self, params: Params, rng: np.random.Generator, sensors: str = "gy86") -> None:
        if sensors not in ("gy86", "ideal"):
            raise ValueError(f"sensors: expected 'gy86' or 'ideal', got {sensors!r}")
        imu_p = params.imu.ideal() if sensors == "ideal" else params.imu
        enc_p = params.encoders.ideal() if sensors == "ideal" else params.encoders
        self.g = params.robot.gravity
        self.imu = Mpu6050(imu_p, params.timing.control_dt, rng, self.g)
        self.cpr = (enc_p.rw_counts_per_rev, enc_p.wheel_counts_per_rev)
        self.mount = (imu_p.mount_x, imu_p.mount_y, imu_p.mount_z)
        """IMU position in the body frame relative to the travel-wheel axle [m]."""

    def reset(self) -> None:
        """New bias and scale draws, empty filters."""
        self.imu.reset()

    def read(self, rotation: Sequence[float], omega_world: Sequence[float],
             accel_point_world: Sequence[float], rw_angle: float, wheel_angle: float) -> Reading:
        """Readings from true motion.

        ``rotation`` is world-from-body as its 9 entries row by row
        (:func:`twin.kinematics.rotation_rows`), ``omega_world`` the body's angular
        velocity [rad/s] and ``accel_point_world`` the IMU point's acceleration [m/s²],
        both in the world frame; the joint angles [rad] are the encoder-side angles
        relative to the body.
        """
        # the specific force f = Rᵀ (a - g_vec), g_vec = (0, 0, -g) (twin.imu.specific_force)
        ax, ay, az = accel_point_world
        f_body = kinematics.rotate_back(rotation, (ax, ay, az + self.g))
        counts = self.imu.sample(kinematics.rotate_back(rotation, omega_world), f_body)
        return Reading(counts, encoder_count(rw_angle, self.cpr[0]),
                       encoder_count(wheel_angle, self.cpr[1]))


class ActuatorChain:
    """The controller's duties through the non-idealities of ``params.actuation`` up
    to the H-bridges, and the bridges' supply.

    Index 0 is the reaction wheel motor, 1 the travel wheel motor.
    """

    def __init__(self, params: Params) -> None:
        a = params.actuation
        self.a = a
        self.motors = (params.motor_rw, params.motor_wheel)
        self.delay = DelayLine(a.delay_samples, np.zeros(2))
        self.battery = Battery(a.battery_model, params.motor_rw.supply_voltage,
                               a.battery_capacity_mah, a.battery_resistance, a.battery_soc)
        self.reset()

    def reset(self) -> None:
        """Empty delay line, full battery."""
        self.delay.reset()
        self.battery.reset()
        self.applied = np.zeros(2)

    def command(self, duty: np.ndarray) -> np.ndarray:
        """Controller duties -> duties that reach the bridges (held for one period).

        Order: computation delay, clip to [-1, 1], PWM steps, dead-zone. The motor
        model takes :attr:`voltage` as its supply.
        """
        d = self.delay.push(np.asarray(duty, float))
        d = np.clip(d, -1.0, 1.0)
        d = pwm_quantize(d, self.a.pwm_bits)
        d = dead_zone(d, self.a.deadzone_duty)
        self.applied = d
        return d

    @property
    def voltage(self) -> float:
        """Present bridge supply voltage [V] (constant, or the sagging battery's)."""
        return self.battery.voltage

    def draw(self, speeds: tuple[float, float], dt: float) -> float:
        """Advance the battery by ``dt`` under the bridges' current; return its voltage."""
        if self.battery.model == "constant":
            return self.battery.voltage
        current = sum(
            bridge_current(d, self.battery.nominal, m.emf_constant, m.resistance, w)
            for d, m, w in zip(self.applied, self.motors, speeds, strict=True)
        )
        return self.battery.step(current, dt)
