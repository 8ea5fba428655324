"""The paper's geared DC motor model (eqs. 1, 15, 16), applied at every physics step.

``tau = clip(Kt/R (V duty - Ke omega), -tau_max, tau_max) - Bv omega``

with omega the joint speed (gearbox output relative to the body) in rad/s, duty the
PWM duty cycle in [-1, 1] and V the H-bridge supply (12 V). The reaction wheel's duty
passes first through the low-pass filter of eq. 1, ``G_lpf = 30/(s+30)``, which protects
its gearbox from torque reversals; it is discretized exactly (zero-order hold) at the
physics rate.
"""

from __future__ import annotations

import math

import numpy as np

from twin.params import Motor


def motor_torque(motor: Motor, duty: float, omega: float, voltage: float | None = None) -> float:
    """Net torque at the gearbox shaft [N m]: electrical torque (clipped) minus friction.

    Parameters
    ----------
    motor : Motor
        Motor constants (Table I).
    duty : float
        PWM duty in [-1, 1]; values outside are saturated.
    omega : float
        Joint speed, output shaft relative to the body [rad/s].
    voltage : float, optional
        Supply voltage [V]; defaults to ``motor.supply_voltage``.
    """
    v = motor.supply_voltage if voltage is None else voltage
    d = min(1.0, max(-1.0, duty))
    electrical = motor.torque_constant / motor.resistance * (v * d - motor.emf_constant * omega)
    electrical = min(motor.max_torque, max(-motor.max_torque, electrical))
    return electrical - motor.viscous_friction * omega


class MotorLaw:
    """:func:`motor_torque` of one motor, its constants looked up once (the 1 kHz path).

    The same operations in the same order as :func:`motor_torque` (``Kt/R`` is the
    product's first factor there too, so holding it precomputed gives the same
    floating-point result); ``tests/test_motor.py`` checks the two agree bit for bit.
    """

    __slots__ = ("emf_constant", "gain", "max_torque", "viscous_friction")

    def __init__(self, motor: Motor) -> None:
        self.gain = motor.torque_constant / motor.resistance
        """Kt/R [N m/V]."""
        self.emf_constant = motor.emf_constant
        self.max_torque = motor.max_torque
        self.viscous_friction = motor.viscous_friction

    def __call__(self, duty: float, omega: float, voltage: float) -> float:
        """Net shaft torque [N m] at ``duty`` (saturated to [-1, 1]), joint speed
        ``omega`` [rad/s] and supply ``voltage`` [V]."""
        # min(hi, max(lo, x)) written out: max keeps lo unless x > lo, min keeps its
        # argument unless it is not < hi (the same result, NaN included)
        d = duty if duty > -1.0 else -1.0
        d = d if d < 1.0 else 1.0
        electrical = self.gain * (voltage * d - self.emf_constant * omega)
        tau_max = self.max_torque
        electrical = electrical if electrical > -tau_max else -tau_max
        electrical = electrical if electrical < tau_max else tau_max
        return electrical - self.viscous_friction * omega


class DutyFilter:
    """First-order low-pass ``a/(s+a)`` on a duty command, exact ZOH at step ``dt`` [s].

    ``y[k+1] = e^{-a dt} y[k] + (1 - e^{-a dt}) u[k]``; ``a = 0`` passes the command through.
    """

    def __init__(self, cutoff_rad_s: float, dt: float) -> None:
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


def saturate_duty(duty: np.ndarray) -> np.ndarray:
    """Clip duties to the H-bridge's [-1, 1]."""
    return np.clip(duty, -1.0, 1.0)
