"""A linear-Gaussian Kalman filter and Rauch–Tung–Striebel smoother over a whole record.

The model is time-invariant with known additive terms per step::

    x[k+1] = F x[k] + c[k] + w[k],    w ~ N(0, Q)
    z[k]   = H x[k] + e[k] + v[k],    v ~ N(0, R)

``c[k]`` is what the known inputs do to the state over a step (``G u[k]``), ``e[k]``
their direct effect on the measurements (``D u[k]``). A NaN in ``z[k]`` means that
measurement is missing at step k (its row and column of H and R are left out).

Forward pass (filterpy's ``predict`` and ``update`` with the Joseph form), then the RTS
backward pass; :func:`rts_smooth` returns both. ``filterpy.kalman.rts_smoother`` has no
input terms (it predicts with ``F x`` alone), so it is the reference only for records
without inputs (``tests/telemetry/test_rts.py`` checks both against it, and inputs by
superposition).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Smoothed:
    """Filtered and smoothed means and covariances of one record of n steps.

    Attributes
    ----------
    x, P
        Smoothed means (n, dim_x) and covariances (n, dim_x, dim_x): given every
        measurement of the record.
    x_filtered, P_filtered
        Filtered means and covariances: given the measurements up to each step.
    """

    x: np.ndarray
    P: np.ndarray
    x_filtered: np.ndarray
    P_filtered: np.ndarray

    @property
    def std(self) -> np.ndarray:
        """Smoothed standard deviation of every state, (n, dim_x)."""
        return np.sqrt(np.maximum(np.einsum("kii->ki", self.P), 0.0))


def rts_smooth(F: np.ndarray, Q: np.ndarray, H: np.ndarray, R: np.ndarray,
               z: np.ndarray, x0: np.ndarray, P0: np.ndarray,
               c: np.ndarray | None = None, e: np.ndarray | None = None) -> Smoothed:
    """Kalman filter forward, RTS smoother backward (module docstring for the model).

    Parameters
    ----------
    F, Q
        State transition (dim_x, dim_x) and process noise covariance per step.
    H, R
        Measurement matrix (dim_z, dim_x) and measurement noise covariance (dim_z, dim_z)
        (diagonal entries are used per measurement when some are missing).
    z
        Measurements (n, dim_z); NaN where missing.
    x0, P0
        Prior mean (dim_x,) and covariance of the state at step 0, before its
        measurement.
    c, e
        Known additive terms (n, dim_x) of the transition from step k to k+1 and
        (n, dim_z) of the measurement at step k; default zeros.

    Returns
    -------
    Smoothed
        Means and covariances at every step.
    """
    z = np.asarray(z, dtype=float)
    n, dim_x = len(z), len(x0)
    c = np.zeros((n, dim_x)) if c is None else np.asarray(c, dtype=float)
    e = np.zeros_like(z) if e is None else np.asarray(e, dtype=float)
    xf = np.zeros((n, dim_x))
    Pf = np.zeros((n, dim_x, dim_x))
    xp = np.zeros((n, dim_x))
    Pp = np.zeros((n, dim_x, dim_x))
    eye = np.eye(dim_x)
    seen = np.isfinite(z)
    full = np.all(seen, axis=1)
    x, P = np.asarray(x0, dtype=float), np.asarray(P0, dtype=float)
    for k in range(n):
        if k:
            # x = F x + c ; P = F P Fᵀ + Q
            x = F @ xf[k - 1] + c[k - 1]
            P = F @ Pf[k - 1] @ F.T + Q
        xp[k], Pp[k] = x, P
        if full[k]:
            h, r, zk = H, R, z[k] - e[k]
        else:
            m = seen[k]
            h, r, zk = H[m], R[np.ix_(m, m)], z[k, m] - e[k, m]
        if len(zk):
            # y = z - H x ; S = H P Hᵀ + R ; K = P Hᵀ S⁻¹
            y = zk - h @ x
            PHt = P @ h.T
            S = h @ PHt + r
            K = np.linalg.solve(S, PHt.T).T
            # x = x + K y ; P = (I - K H) P (I - K H)ᵀ + K R Kᵀ (Joseph form)
            x = x + K @ y
            I_KH = eye - K @ h
            P = I_KH @ P @ I_KH.T + K @ r @ K.T
        xf[k], Pf[k] = x, P
    xs, Ps = xf.copy(), Pf.copy()
    for k in range(n - 2, -1, -1):
        # C = P_k Fᵀ P⁻_{k+1}⁻¹ ; x_k = x_k + C (xs_{k+1} - x⁻_{k+1}) ;
        # P_k = P_k + C (Ps_{k+1} - P⁻_{k+1}) Cᵀ
        C = np.linalg.solve(Pp[k + 1], F @ Pf[k]).T
        xs[k] = xf[k] + C @ (xs[k + 1] - xp[k + 1])
        Ps[k] = Pf[k] + C @ (Ps[k + 1] - Pp[k + 1]) @ C.T
    return Smoothed(xs, Ps, xf, Pf)
