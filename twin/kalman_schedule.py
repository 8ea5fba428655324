"""The covariance recursion of a linear Kalman filter, computed once and shared.

For a filter whose F, B, H, Q and R are constant, the gain ``K_n`` and the covariance
``P_n`` after ``n`` updates follow from the Riccati recursion alone::

    P⁻ = F P_{n-1} Fᵀ + Q,   K_n = P⁻ Hᵀ (H P⁻ Hᵀ + R)⁻¹,   P_n = (I − K_n H) P⁻ (…)ᵀ + K_n R K_nᵀ

They never depend on the inputs or the measurements. Every run of the twin with the
same sensor parameters therefore computes the very same sequence, and most of a
filterpy ``KalmanFilter``'s cost per step is that recursion. A :class:`GainSchedule`
keeps the sequence as the first filter to reach each step computed it (with filterpy's
own ``predict``/``update``); later filters at that step only move their state with
filterpy's ``predict_steadystate``/``update_steadystate`` functions and the recorded
gain, which is the same arithmetic ``update`` does once it has its gain, so every value
is bit for bit what a plain filterpy filter gives (``tests/test_estimator.py``).

The recursion reaches an exact floating-point fixed point (P_n equal bit for bit to
P_{n−1}; then every later P and K equal the last ones): the schedule stops growing there
(after ~8900 updates for the twin's default IMU in float64, ~3600 in float32).
"""

from __future__ import annotations

import threading

import numpy as np


class GainSchedule:
    """``(K_n, P_n)`` for n = 0, 1, … updates of one filter model, grown on demand.

    Entries are read-only arrays. Filters on several threads may share a schedule: a
    step is recorded once, by the first filter that reaches it.
    """

    def __init__(self) -> None:
        self._gains: list[np.ndarray] = []
        self._covariances: list[np.ndarray] = []
        self.fixed_point: int | None = None
        """Index of the first entry equal to its predecessor's P (None: not reached)."""
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._gains)

    def lookup(self, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """``(K_n, P_n)`` if known, else None (the caller computes and :meth:`record` s it)."""
        if n < len(self._gains):
            return self._gains[n], self._covariances[n]
        if self.fixed_point is not None:
            return self._gains[-1], self._covariances[-1]
        return None

    def record(self, n: int, gain: np.ndarray, covariance: np.ndarray) -> None:
        """Keep ``(K_n, P_n)`` computed by a full filter step (ignored if known)."""
        with self._lock:
            if n != len(self._gains) or self.fixed_point is not None:
                return
            gain, covariance = gain.copy(), covariance.copy()
            gain.flags.writeable = covariance.flags.writeable = False
            self._gains.append(gain)
            self._covariances.append(covariance)
            if n > 0 and np.array_equal(covariance, self._covariances[-2]):
                self.fixed_point = n
