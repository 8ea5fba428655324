"""Roll, pitch and yaw of the body, and their rates, from a rigid-body pose.

Convention: the body's orientation is ``R = Rz(γ) Rx(φ) Ry(ψ)`` (yaw γ, then roll φ about
the heading's forward axis x, then pitch ψ about the wheel axle y), right-handed. With
γ = 0 this is the paper's eqs. 2–4 structure: roll tips the whole robot about the
contact, pitch tips the body about the axle. (The paper's y axis points the other way,
p_y = +h sin φ; the dynamics are mirror-symmetric in y, so nothing else changes.)
"""

from __future__ import annotations

import math

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for (3,) float arrays (``np.cross`` costs ~50 µs a call in the hot loop).

    The products are taken on Python floats (one ``tolist`` each): the same IEEE
    double operations as on numpy scalars, at a fraction of their per-element cost.
    """
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def rot_x(a: float) -> np.ndarray:
    """Rotation matrix about x by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation matrix about y by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation matrix about z by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_rotation(roll: float, pitch: float, yaw: float = 0.0) -> np.ndarray:
    """``R = Rz(yaw) Rx(roll) Ry(pitch)``, world from body."""
    return rot_z(yaw) @ rot_x(roll) @ rot_y(pitch)


def euler_from_rotation(r: np.ndarray) -> tuple[float, float, float]:
    """(roll φ, pitch ψ, yaw γ) [rad] of ``R = Rz(γ) Rx(φ) Ry(ψ)``.

    The bottom row of R is ``[-cos φ sin ψ, sin φ, cos φ cos ψ]``, independent of yaw.
    """
    (_, r01, _), (_, r11, _), (r20, r21, r22) = np.asarray(r).tolist()
    roll = math.atan2(r21, math.hypot(r20, r22))
    pitch = math.atan2(-r20, r22)
    yaw = math.atan2(-r01, r11)
    return roll, pitch, yaw


def rate_basis(roll: float, yaw: float) -> np.ndarray:
    """Columns: world axes of the yaw, roll and pitch rates, ``ω = E [γ̇, φ̇, ψ̇]``."""
    cg, sg = math.cos(yaw), math.sin(yaw)
    cr, sr = math.cos(roll), math.sin(roll)
    return np.array([[0.0, cg, -sg * cr], [0.0, sg, cg * cr], [1.0, 0.0, sr]])


def euler_rates(omega_world: np.ndarray, roll: float, yaw: float) -> tuple[float, float, float]:
    """(φ̇, ψ̇, γ̇) [rad/s] from the body's angular velocity in world axes."""
    yaw_rate, roll_rate, pitch_rate = np.linalg.solve(rate_basis(roll, yaw), omega_world)
    return float(roll_rate), float(pitch_rate), float(yaw_rate)


def rotation_from_quaternion(q: tuple[float, float, float, float]) -> np.ndarray:
    """3×3 rotation of a PyBullet quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_rotation(r: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x = 0.25 * s, (r[2, 1] - r[1, 2]) / s
        y, z = (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        w, x = (r[2, 1] - r[1, 2]) / s, 0.25 * s
        y, z = (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        w, x = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s
        y, z = 0.25 * s, (r[1, 2] + r[2, 1]) / s
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        w, x = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s
        y, z = (r[1, 2] + r[2, 1]) / s, 0.25 * s
    return (float(x), float(y), float(z), float(w))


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
