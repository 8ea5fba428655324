"""Roll, pitch and yaw of the body, and their rates, from a rigid-body pose.

The hot path works on Python floats: a rotation as its 9 entries row by row
(:func:`rotation_rows`), vectors as 3-tuples. For a handful of numbers that is several
times faster than numpy arrays, and elementwise it is the same IEEE arithmetic.

Convention: the body's orientation is ``R = Rz(γ) Rx(φ) Ry(ψ)`` (yaw γ, then roll φ about
the heading's forward axis x, then pitch ψ about the wheel axle y), right-handed. With
γ = 0 this is the paper's eqs. 2–4 structure: roll tips the whole robot about the
contact, pitch tips the body about the axle. (The paper's y axis points the other way,
p_y = +h sin φ; the dynamics are mirror-symmetric in y, so nothing else changes.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for (3,) float arrays (``np.cross`` costs ~50 µs a call in the hot loop).

    The products are taken on Python floats (:func:`cross`): the same IEEE double
    operations as on numpy scalars, at a fraction of their per-element cost.
    """
    return np.array(cross(a.tolist(), b.tolist()))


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


def euler_from_rows(r: Sequence[float]) -> tuple[float, float, float]:
    """(roll φ, pitch ψ, yaw γ) [rad] of R given as its 9 entries, row by row.

    The bottom row of R is ``[-cos φ sin ψ, sin φ, cos φ cos ψ]``, independent of yaw.
    """
    roll = math.atan2(r[7], math.hypot(r[6], r[8]))
    pitch = math.atan2(-r[6], r[8])
    yaw = math.atan2(-r[1], r[4])
    return roll, pitch, yaw


def rate_basis(roll: float, yaw: float) -> np.ndarray:
    """Columns: world axes of the yaw, roll and pitch rates, ``ω = E [γ̇, φ̇, ψ̇]``."""
    cg, sg = math.cos(yaw), math.sin(yaw)
    cr, sr = math.cos(roll), math.sin(roll)
    return np.array([[0.0, cg, -sg * cr], [0.0, sg, cg * cr], [1.0, 0.0, sr]])


def euler_rates(omega_world: Sequence[float], roll: float,
                yaw: float) -> tuple[float, float, float]:
    """(φ̇, ψ̇, γ̇) [rad/s] from the body's angular velocity in world axes.

    ``ω = E [γ̇, φ̇, ψ̇]`` (:func:`rate_basis`) solved in closed form: the x and y rows
    give ``φ̇ = cos γ ω_x + sin γ ω_y`` and ``cos φ ψ̇ = cos γ ω_y − sin γ ω_x``, the z row
    ``γ̇ = ω_z − sin φ ψ̇``. Singular at φ = ±90° (the robot lying on its side).
    """
    wx, wy, wz = omega_world
    cg, sg = math.cos(yaw), math.sin(yaw)
    roll_rate = cg * wx + sg * wy
    pitch_rate = (cg * wy - sg * wx) / math.cos(roll)
    return roll_rate, pitch_rate, wz - math.sin(roll) * pitch_rate


def rotation_rows(q: Sequence[float]) -> tuple[float, ...]:
    """The 9 entries, row by row, of the rotation of a PyBullet quaternion (x, y, z, w)."""
    x, y, z, w = q
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    )


def rotate(r: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """``R v`` for R given as its 9 entries row by row and a 3-vector, on Python floats."""
    v0, v1, v2 = v
    return (r[0] * v0 + r[1] * v1 + r[2] * v2,
            r[3] * v0 + r[4] * v1 + r[5] * v2,
            r[6] * v0 + r[7] * v1 + r[8] * v2)


def rotate_back(r: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """``Rᵀ v`` for R given as its 9 entries row by row and a 3-vector, on Python floats."""
    v0, v1, v2 = v
    return (r[0] * v0 + r[3] * v1 + r[6] * v2,
            r[1] * v0 + r[4] * v1 + r[7] * v2,
            r[2] * v0 + r[5] * v1 + r[8] * v2)


def cross(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    """a × b on Python floats."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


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
