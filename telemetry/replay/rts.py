"""A linear-Gaussian Kalman filter and Rauch–Tung–Striebel smoother over a whole record.

The model is time-invariant with known additive terms per step::

    x[k+1] = F x[k] + c[k] + w[k],    w ~ N(0, Q)
    z[k]   = H x[k] + e[k] + v[k],    v ~ N(0, R)

``c[k]`` is what the known inputs do to the state over a step (``G u[k]``), ``e[k]``
their direct effect on the measurements (``D u[k]``). A NaN in ``z[k]`` means that
measurement is missing at step k (its row and column of H and R are left out).

Forward pass (filterpy's ``predict`` and ``update``; the covariance update in the short
form ``(I − K H) P``, symmetrized), then the RTS backward pass; :func:`rts_smooth`
returns both. ``filterpy.kalman.rts_smoother`` has no input terms (it predicts with
``F x`` alone), so it is the reference only for records without inputs
(``tests/telemetry/test_rts.py`` checks against it, and the inputs by superposition).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv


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
               c: np.ndarray | None = None, e: np.ndarray | None = None,
               blocks: list[slice] | None = None) -> Smoothed:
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
    blocks
        Slices of state blocks that never couple (F, Q, H, R and P0 block diagonal, as
        independent axes): the smoother gains are then solved per block, which is
        cheaper than one solve of the whole state.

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
    seen = np.isfinite(z)
    full = np.all(seen, axis=1)
    some = np.any(seen, axis=1)
    ze = z - e
    Ft, Ht = F.T, H.T
    x, P = np.asarray(x0, dtype=float), np.asarray(P0, dtype=float)
    for k in range(n):
        if k:
            # x = F x + c ; P = F P Fᵀ + Q
            x = F @ x + c[k - 1]
            P = F @ P @ Ft + Q
        xp[k], Pp[k] = x, P
        if full[k]:
            h, ht, r, zk = H, Ht, R, ze[k]
        elif some[k]:
            m = seen[k]
            h, r, zk = H[m], R[np.ix_(m, m)], ze[k, m]
            ht = h.T
        if some[k]:
            # y = z - H x ; S = H P Hᵀ + R ; K = P Hᵀ S⁻¹ (Cholesky solve, S is SPD)
            PHt = P @ ht
            K = _spd_solve(h @ PHt + r, PHt.T).T
            # x = x + K y ; P = (I - K H) P, symmetrized against round-off
            x = x + K @ (zk - h @ x)
            P = P - K @ PHt.T
            P = 0.5 * (P + P.T)
        xf[k], Pf[k] = x, P
    xs, Ps = xf.copy(), Pf.copy()
    if n > 1:
        # C_k = P_k Fᵀ P⁻_{k+1}⁻¹ for every k at once (covariances only, no data)
        FP = F @ Pf[:-1]
        if blocks is None:
            C = np.linalg.solve(Pp[1:], FP).transpose(0, 2, 1)
        else:
            C = np.zeros_like(FP)
            for b in blocks:
                C[:, b, b] = np.linalg.solve(Pp[1:, b, b], FP[:, b, b]).transpose(0, 2, 1)
        for k in range(n - 2, -1, -1):
            # x_k = x_k + C (xs_{k+1} - x⁻_{k+1}) ; P_k = P_k + C (Ps_{k+1} - P⁻_{k+1}) Cᵀ
            Ck = C[k]
            xs[k] = xf[k] + Ck @ (xs[k + 1] - xp[k + 1])
            Ps[k] = Pf[k] + Ck @ (Ps[k + 1] - Pp[k + 1]) @ Ck.T
    return Smoothed(xs, Ps, xf, Pf)


def _spd_solve(S: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``S⁻¹ B`` for a symmetric positive definite S (LAPACK ``dposv``: a Cholesky
    solve, without ``np.linalg.solve``'s per-call checks, which cost more than the
    solve at these sizes).

    Raises
    ------
    np.linalg.LinAlgError
        S is not positive definite.
    """
    _, out, info = dposv(S, B)
    if info != 0:
        raise np.linalg.LinAlgError(f"innovation covariance not positive definite ({info})")
    return out
