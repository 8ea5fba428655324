"""Tilt kinematics shared by the IMU model, the estimator and the simulation.

Convention: the body's orientation is ``R_world_from_body = Rz(yaw) Rx(roll) Ry(pitch)``,
roll about the world travel axis x, then pitch about the body's axle y (right-handed
rotations, z up). Gravity points along world -z. With this convention the specific force
measured by a body-fixed accelerometer at rest is ``g (-sin ψ cos φ, sin φ, cos ψ cos φ)``
and the body rates are ``ω = (cos ψ φ̇, ψ̇, sin ψ φ̇)`` plus yaw-rate terms.
"""

from __future__ import annotations

import math

import numpy as np


def rot_x(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` [rad] about x, (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` [rad] about y, (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` [rad] about z, (3, 3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def world_from_body(roll: float, pitch: float, yaw: float = 0.0) -> np.ndarray:
    """``Rz(yaw) Rx(roll) Ry(pitch)``, (3, 3)."""
    return rot_z(yaw) @ rot_x(roll) @ rot_y(pitch)


def tilt_from_specific_force(fx: float, fy: float, fz: float) -> tuple[float, float]:
    """Roll and pitch [rad] of a body at rest from its body-frame specific force.

    Inverts ``f = g (-sin ψ cos φ, sin φ, cos ψ cos φ)``:
    ``φ = atan2(f_y, sqrt(f_x² + f_z²))``, ``ψ = atan2(-f_x, f_z)``. Any linear
    acceleration of the sensor appears as an angle error.
    """
    return math.atan2(fy, math.sqrt(fx * fx + fz * fz)), math.atan2(-fx, fz)


def tilt_rates(wx: float, wy: float, wz: float, pitch: float) -> tuple[float, float]:
    """Roll and pitch rates [rad/s] from body rates (ignoring yaw rate).

    From ``ω = (cos ψ φ̇, ψ̇, sin ψ φ̇)``: ``φ̇ = cos ψ ω_x + sin ψ ω_z``, ``ψ̇ = ω_y``.
    """
    return math.cos(pitch) * wx + math.sin(pitch) * wz, wy
