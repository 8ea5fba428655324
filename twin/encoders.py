"""Incremental encoders and the paper's speed estimate.

The encoders sit on the motor side of each gearbox and count the joint angle relative to
the body. Speeds are the paper's "Euler backward approximation with low pass filter"
(Neves & Angélico, Sec. II): ``ω_k = 2π (c_k - c_{k-1}) / (N Ts)`` followed by a
first-order low-pass ``y_k = a y_{k-1} + (1 - a) ω_k``, ``a = exp(-2π f_c Ts)`` (the
exact discretization of ``2π f_c / (s + 2π f_c)`` for a held input).
"""

from __future__ import annotations

import math


def encoder_count(angle: float, counts_per_rev: int) -> int:
    """Integer count of an ideal quadrature encoder at ``angle`` [rad] (floor)."""
    return math.floor(angle * counts_per_rev / (2.0 * math.pi))


class SpeedEstimator:
    """Backward-Euler difference of encoder counts plus a first-order low-pass.

    Parameters
    ----------
    counts_per_rev
        Encoder counts per output revolution.
    dt
        Sample period Ts [s].
    cutoff_hz
        Low-pass cutoff f_c [Hz]; 0 disables the filter.
    """

    def __init__(self, counts_per_rev: int, dt: float, cutoff_hz: float) -> None:
        self.rad_per_count = 2.0 * math.pi / counts_per_rev
        self.dt = dt
        self.keep = math.exp(-2.0 * math.pi * cutoff_hz * dt) if cutoff_hz > 0 else 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the previous count and the filter state."""
        self._last: int | None = None
        self.speed = 0.0

    def update(self, count: int) -> float:
        """Speed estimate [rad/s] after a new count (0 on the first call)."""
        if self._last is None:
            self._last = count
            return self.speed
        raw = (count - self._last) * self.rad_per_count / self.dt
        self._last = count
        self.speed = self.keep * self.speed + (1.0 - self.keep) * raw
        return self.speed
