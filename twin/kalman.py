"""A linear Kalman filter with constant matrices, written out with its equations.

The textbook discrete filter (the symbols of filterpy's ``KalmanFilter``, which it
replaces here so that no library internal needs setting)::

    x_k = F x_{k-1} + B u_k + w_k,   w ~ N(0, Q)        (process)
    z_k = H x_k + v_k,               v ~ N(0, R)        (measurement)

Each line of :meth:`KalmanFilter.predict` and :meth:`KalmanFilter.update` carries its
equation as a comment. The arithmetic is filterpy's, operation for operation (``np.dot``
in the same order, the Joseph-form covariance update), so the two give the same bits:
``tests/test_estimator.py`` runs them side by side. What filterpy leaves to attribute
patching is a constructor argument here: the dtype of every matrix (float32 mirrors a
single-precision firmware; numpy keeps it through every product) and the inverse of
the innovation covariance.

The gain and covariance do not depend on the data (the Riccati recursion), so a step
whose ``K`` and ``P`` are already known (:mod:`twin.kalman_schedule`) needs only the
state's two lines, :meth:`KalmanFilter.step_with_gain`: the same arithmetic ``predict``
and ``update`` do for ``x`` once ``K`` is known.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy import dot


class KalmanFilter:
    """Linear Kalman filter with constant F, B, H, Q, R (module docstring).

    Parameters
    ----------
    F, B, H, Q, R
        State transition (n, n), input (n, m), measurement (p, n), process noise (n, n)
        and measurement noise (p, p) matrices; converted to ``dtype``.
    x0, P0
        Initial state (n, 1) and covariance (n, n).
    dtype
        The precision of every array and product.
    inverse
        ``S -> S⁻¹`` for the innovation covariance (p, p); default ``np.linalg.inv``.
    """

    def __init__(self, F: np.ndarray, B: np.ndarray, H: np.ndarray, Q: np.ndarray,
                 R: np.ndarray, x0: np.ndarray, P0: np.ndarray, *,
                 dtype: type | np.dtype = np.float64,
                 inverse: Callable[[np.ndarray], np.ndarray] = np.linalg.inv) -> None:
        self.dtype = np.dtype(dtype)
        self.F, self.B, self.H, self.Q, self.R = (
            np.array(m, dtype=self.dtype) for m in (F, B, H, Q, R))
        self.inverse = inverse
        self.I = np.eye(self.F.shape[0], dtype=self.dtype)
        self.x = np.array(x0, dtype=self.dtype)
        self.P = np.array(P0, dtype=self.dtype)
        self.K = np.zeros((self.F.shape[0], self.H.shape[0]), dtype=self.dtype)

    def predict(self, u: np.ndarray) -> None:
        """Time update with input ``u`` (m, 1)."""
        # x⁻ = F x + B u
        self.x = dot(self.F, self.x) + dot(self.B, u)
        # P⁻ = F P Fᵀ + Q
        self.P = dot(dot(self.F, self.P), self.F.T) + self.Q

    def update(self, z: np.ndarray) -> None:
        """Measurement update with ``z`` (p, 1)."""
        # y = z − H x⁻                          (innovation)
        y = z - dot(self.H, self.x)
        PHT = dot(self.P, self.H.T)
        # S = H P⁻ Hᵀ + R                       (innovation covariance)
        S = dot(self.H, PHT) + self.R
        # K = P⁻ Hᵀ S⁻¹                         (gain)
        self.K = dot(PHT, self.inverse(S))
        # x = x⁻ + K y
        self.x = self.x + dot(self.K, y)
        # P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ  (Joseph form: symmetric for any K)
        I_KH = self.I - dot(self.K, self.H)
        self.P = dot(dot(I_KH, self.P), I_KH.T) + dot(dot(self.K, self.R), self.K.T)

    def step_with_gain(self, u: np.ndarray, z: np.ndarray, K: np.ndarray,
                       P: np.ndarray) -> None:
        """:meth:`predict` then :meth:`update` when this step's gain ``K`` and posterior
        covariance ``P`` are known: only the state moves."""
        # x⁻ = F x + B u
        x = dot(self.F, self.x) + dot(self.B, u)
        # x = x⁻ + K (z − H x⁻)
        self.x = x + dot(K, z - dot(self.H, x))
        self.K, self.P = K, P
