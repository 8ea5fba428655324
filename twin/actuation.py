"""Actuator non-idealities between the controller's duty and the joint torque.

Pure pieces, each off by default (:class:`twin.sensor_params.Actuation`):

* :func:`dead_zone` and :func:`pwm_quantize` act on the duty;
* :class:`DelayLine` holds commands for a computation delay of whole samples;
* :class:`Battery` gives the H-bridge supply: constant, or a 3-cell LiPo whose
  terminal voltage sags with the load current and the drawn charge;
* :class:`BacklashTransmission` is the gearbox with backlash.

Backlash: of the two ways docs/paper-check.md names, this is the transmission model. The motor
side is a rotor of inertia ``J_m`` (reflected to the output shaft) with its own angle and
speed relative to the body; the mesh passes ``τ = k·dz(θ_m − θ_j) + c·(ω_m − ω_j)`` only
when the angle difference is outside ±half the band (``dz`` removes the band), so
inside the band motor and wheel are exactly decoupled: the motor only spins its rotor
and the joint gets zero torque. The rotor is integrated at the physics rate with a
semi-implicit step (implicit in the mesh spring and damper, the joint state held over
the step), stable for the stiff mesh. It needs no URDF change; the encoder, which sits on
the motor, reads the rotor angle.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


def dead_zone(duty: np.ndarray, width: float) -> np.ndarray:
    """Classic dead-zone on duty in [-1, 1]: 0 inside ±width, ``d − width·sign(d)`` outside."""
    if width <= 0.0:
        return duty
    return np.where(np.abs(duty) <= width, 0.0, duty - width * np.sign(duty))


def pwm_quantize(duty: np.ndarray, bits: int) -> np.ndarray:
    """Round duty to the nearest of ``2^bits − 1`` compare steps per direction (0 = off)."""
    if bits <= 0:
        return duty
    steps = float((1 << bits) - 1)
    return np.rint(np.clip(duty, -1.0, 1.0) * steps) / steps


class DelayLine:
    """A FIFO of ``n`` samples: ``push(u)`` returns the value pushed ``n`` calls ago.

    Before ``n`` values have been pushed it returns ``initial``.
    """

    def __init__(self, n: int, initial: np.ndarray) -> None:
        self.n = n
        self.initial = np.array(initial, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Fill with the initial value."""
        self._q: deque[np.ndarray] = deque(self.initial.copy() for _ in range(self.n))

    def push(self, u: np.ndarray) -> np.ndarray:
        """Insert ``u``; return the delayed value."""
        if self.n == 0:
            return np.asarray(u, dtype=float)
        self._q.append(np.array(u, dtype=float))
        return self._q.popleft()


LIPO_OCV: tuple[tuple[float, ...], tuple[float, ...]] = (
    (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
    (3.27, 3.61, 3.69, 3.73, 3.77, 3.79, 3.82, 3.87, 3.92, 3.98, 4.06, 4.20),
)
"""Open-circuit voltage of one LiPo cell [V] against state of charge (typical discharge
curve at low rate; assumption, not a datasheet of the paper's pack)."""


class Battery:
    """H-bridge supply voltage [V].

    ``model="constant"``: always ``nominal``. ``model="lipo3s"``: three cells in series,
    ``V = 3·OCV(SoC) − R_int·I``, ``dSoC/dt = −I / capacity``, with I the battery
    current (positive discharging).
    """

    def __init__(
        self, model: str, nominal: float, capacity_mah: float, resistance: float, soc: float
    ) -> None:
        self.model = model
        self.nominal = nominal
        self.capacity_c = capacity_mah * 3.6
        self.resistance = resistance
        self.soc0 = soc
        self.reset()

    def reset(self) -> None:
        """Back to the initial charge, no load."""
        self.soc = self.soc0
        self.voltage = self.open_circuit()

    def open_circuit(self) -> float:
        """Open-circuit voltage [V] at the present state of charge."""
        if self.model == "constant":
            return self.nominal
        return 3.0 * float(np.interp(self.soc, *LIPO_OCV))

    def step(self, current: float, dt: float) -> float:
        """Draw ``current`` [A] for ``dt`` [s]; return the terminal voltage [V]."""
        if self.model == "constant":
            return self.nominal
        self.soc = min(1.0, max(0.0, self.soc - current * dt / self.capacity_c))
        self.voltage = self.open_circuit() - self.resistance * current
        return self.voltage


def bridge_current(duty: float, voltage: float, emf_constant: float, resistance: float,
                   speed: float) -> float:
    """Battery current [A] of one H-bridge and DC motor (averaged over a PWM period).

    Motor current ``i = (d V − K_e ω) / R``; the bridge draws ``d·i`` from the supply.
    """
    return duty * (duty * voltage - emf_constant * speed) / resistance


class BacklashTransmission:
    """Gearbox with a backlash band between a motor rotor and the joint.

    Parameters
    ----------
    band
        Full backlash band [rad] (> 0).
    rotor_inertia
        Motor-side inertia J_m [kg m²] reflected to the output shaft.
    stiffness, damping
        Mesh stiffness k [N m/rad] and damping c [N m s/rad] outside the band.
    """

    def __init__(self, band: float, rotor_inertia: float, stiffness: float,
                 damping: float) -> None:
        if band <= 0.0:
            raise ValueError("band: must be > 0 rad")
        self.half = 0.5 * band
        self.J = rotor_inertia
        self.k = stiffness
        self.c = damping
        self.reset()

    def reset(self, angle: float = 0.0, speed: float = 0.0) -> None:
        """Rotor at ``angle`` [rad] and ``speed`` [rad/s] (relative to the body), centred."""
        self.angle = angle
        self.speed = speed
        self.torque = 0.0

    def engaged(self, joint_angle: float) -> bool:
        """True when the rotor is against one flank of the band."""
        return abs(self.angle - joint_angle) > self.half

    def step(self, motor_torque: float, joint_angle: float, joint_speed: float,
             dt: float) -> float:
        """Advance the rotor by ``dt`` under ``motor_torque``; return the joint torque.

        Semi-implicit Euler: with δ = θ_m − θ_j and the flank side s chosen from the
        current δ, solve
        ``J (ω' − ω) / dt = τ_m − k (δ + dt ω' − dt ω_j − s h) − c (ω' − ω_j)``
        for ω', then θ' = θ + dt ω'. The returned mesh torque acts on the joint (and its
        reaction on the body, as a motor torque does).
        """
        delta = self.angle - joint_angle
        if delta > self.half:
            k, c, edge = self.k, self.c, self.half
        elif delta < -self.half:
            k, c, edge = self.k, self.c, -self.half
        else:
            k, c, edge = 0.0, 0.0, 0.0
        spring0 = delta - edge - dt * joint_speed
        num = self.J * self.speed + dt * (motor_torque - k * spring0 + c * joint_speed)
        speed = num / (self.J + dt * dt * k + dt * c)
        self.speed = speed
        self.angle += dt * speed
        new_delta = self.angle - joint_angle - dt * joint_speed
        torque = 0.0
        if k > 0.0 and math.copysign(1.0, new_delta - edge) == math.copysign(1.0, edge):
            # a flank pushes, never pulls: clip the damper's share at separation
            torque = k * (new_delta - edge) + c * (speed - joint_speed)
            torque = max(0.0, torque) if edge > 0 else min(0.0, torque)
        self.torque = torque
        return torque
