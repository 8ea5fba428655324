"""The covariance recursion of a linear Kalman filter, computed once and shared.

For a filter whose F, B, H, Q and R are constant, the gain ``K_n`` and the covariance
``P_n`` after ``n`` updates follow from the Riccati recursion alone::

    P⁻ = F P_{n-1} Fᵀ + Q,   K_n = P⁻ Hᵀ (H P⁻ Hᵀ + R)⁻¹,   P_n = (I − K_n H) P⁻ (…)ᵀ + K_n R K_nᵀ

They never depend on the inputs or the measurements. Every run of the twin with the
same sensor parameters therefore computes the very same sequence, and most of a
Kalman filter's cost per step is that recursion. A :class:`GainSchedule` keeps the
sequence as the first filter to reach each step computed it (with the full
``predict``/``update`` of :class:`twin.kalman.KalmanFilter`); later filters at that
step only move their state with the recorded gain
(:meth:`~twin.kalman.KalmanFilter.step_with_gain`), which is the same arithmetic
``update`` does once it has its gain, so every value is bit for bit what a filter
without a schedule gives (``tests/test_estimator.py``).

The schedules of the filter models seen so far are kept by a :class:`GainSchedules`,
keyed on the model (its covariances, period and precision). The estimator takes one
(default :data:`SCHEDULES`, the process's); ``SCHEDULES.clear()`` forgets them, and an
estimator given none computes every step in full. A run logs the same bytes in every
case (``tests/test_estimator.py``).

The recursion reaches an exact floating-point fixed point (P_n equal bit for bit to
P_{n−1}; then every later P and K equal the last ones): the schedule stops growing there
(after ~8900 updates for the twin's default IMU in float64, ~3600 in float32).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Hashable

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


class GainSchedules:
    """The :class:`GainSchedule` of each filter model, by a key naming the model.

    A documented cache, least recently used out: a study sweeping the IMU noise makes a
    new model per value, and each schedule holds at most ~4 MB.

    Parameters
    ----------
    maxsize
        Models kept.
    """

    def __init__(self, maxsize: int = 8) -> None:
        self.maxsize = maxsize
        self._schedules: OrderedDict[Hashable, GainSchedule] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._schedules)

    def schedule(self, model: Hashable) -> GainSchedule:
        """The schedule of ``model`` (everything that fixes F, B, H, Q, R, P₀ and the
        dtype), a new empty one the first time."""
        with self._lock:
            found = self._schedules.get(model)
            if found is None:
                found = self._schedules[model] = GainSchedule()
                if len(self._schedules) > self.maxsize:
                    self._schedules.popitem(last=False)
            else:
                self._schedules.move_to_end(model)
            return found

    def clear(self) -> None:
        """Forget every schedule."""
        with self._lock:
            self._schedules.clear()


SCHEDULES = GainSchedules()
"""The process's schedules: the default of :class:`twin.estimator.Estimator`."""
