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


class DriveTorques:
    """Both motors' :func:`motor_torque` and duty filters (:class:`DutyFilter`) as one
    call per physics step (the 1 kHz path).

    ``drive(duty_rw, duty_wheel, w_rw, w_wheel, voltage)`` filters both duties one step,
    then applies the motor law to each; it returns ``(tau_rw, tau_wheel)`` [N m]. The
    same operations in the same order as :func:`motor_torque` on the output of
    :class:`DutyFilter` (cutoff 0: the duty passes), with every constant unpacked once
    per call; ``tests/test_motor.py`` checks the two agree bit for bit.
    """

    __slots__ = ("_constants", "filtered")

    def __init__(self, rw: Motor, wheel: Motor, dt: float) -> None:
        # keep = e^{-a dt} of each duty filter, None for a pass-through (cutoff 0)
        keep = [math.exp(-m.lpf_cutoff * dt) if m.lpf_cutoff != 0.0 else None
                for m in (rw, wheel)]
        self._constants = (
            keep[0], 1.0 - (keep[0] or 0.0), rw.torque_constant / rw.resistance, rw.emf_constant,
            rw.max_torque, rw.viscous_friction,
            keep[1], 1.0 - (keep[1] or 0.0), wheel.torque_constant / wheel.resistance,
            wheel.emf_constant, wheel.max_torque, wheel.viscous_friction,
        )
        self.filtered = (0.0, 0.0)
        """The duty filters' outputs after the last call (rw, wheel)."""

    def __call__(self, duty_rw: float, duty_wheel: float, w_rw: float, w_wheel: float,
                 voltage: float) -> tuple[float, float]:
        """Shaft torques [N m] at duties in [-1, 1] (before the filters), joint speeds
        [rad/s] and supply ``voltage`` [V]."""
        (keep_r, pass_r, gain_r, emf_r, max_r, fric_r,
         keep_w, pass_w, gain_w, emf_w, max_w, fric_w) = self._constants
        y_rw, y_wheel = self.filtered
        y_rw = duty_rw if keep_r is None else keep_r * y_rw + pass_r * duty_rw
        y_wheel = duty_wheel if keep_w is None else keep_w * y_wheel + pass_w * duty_wheel
        self.filtered = (y_rw, y_wheel)
        # min(hi, max(lo, x)) written out: max keeps lo unless x > lo, min keeps its
        # argument unless it is not < hi (the same result, NaN included)
        d = y_rw if y_rw > -1.0 else -1.0
        d = d if d < 1.0 else 1.0
        e = gain_r * (voltage * d - emf_r * w_rw)
        e = e if e > -max_r else -max_r
        e = e if e < max_r else max_r
        tau_rw = e - fric_r * w_rw
        d = y_wheel if y_wheel > -1.0 else -1.0
        d = d if d < 1.0 else 1.0
        e = gain_w * (voltage * d - emf_w * w_wheel)
        e = e if e > -max_w else -max_w
        e = e if e < max_w else max_w
        return tau_rw, e - fric_w * w_wheel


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
