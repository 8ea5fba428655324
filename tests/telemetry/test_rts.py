"""The two-pass smoother (telemetry/replay/rts.py) against filterpy's.

Reference: filterpy's ``KalmanFilter.batch_filter`` and ``rts_smoother`` (Joseph-form
update, ``inv`` for the smoother gain), an independent implementation of the same
equations. Tolerance 1e-9 relative for the filter: the two differ only in round-off (the
covariance update's form, Cholesky vs LU solves); the smoother's covariances within the
round-off its gain's inverse amplifies (machine epsilon times the predicted covariance's
condition number). filterpy's smoother predicts with ``F x`` alone (no inputs), so
inputs are checked by superposition: for a linear model the smoothed state with known
inputs equals the inputs' deterministic response plus the smoothed state of the
remaining measurements without inputs, to round-off.
"""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from telemetry.replay.rts import rts_smooth


def _model() -> tuple[np.ndarray, ...]:
    """A constant-acceleration track with a bias state, position and biased rate measured."""
    ts = 0.01
    F = np.array([[1.0, ts, 0.5 * ts * ts, 0.0], [0.0, 1.0, ts, 0.0], [0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0]])
    Q = np.diag([1e-8, 1e-6, 1e-2, 1e-7])
    H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 1.0]])
    R = np.diag([1e-3, 1e-4])
    return F, Q, H, R


def _simulate(rng: np.random.Generator, n: int, c: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    F, Q, H, R = _model()
    x = np.array([0.1, -0.2, 0.5, 0.05])
    xs, zs = [], []
    for k in range(n):
        xs.append(x)
        zs.append(H @ x + rng.multivariate_normal(np.zeros(2), R))
        x = F @ x + rng.multivariate_normal(np.zeros(4), Q) + (0.0 if c is None else c[k])
    return np.array(xs), np.array(zs)


def _filterpy(z: np.ndarray, x0: np.ndarray, P0: np.ndarray) -> tuple[np.ndarray, ...]:
    """filterpy with the prior at row 0 *before* its update (as rts_smooth takes it):
    row 0 is updated by hand, the rest by batch_filter; missing rows are None."""
    F, Q, H, R = _model()
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.F, kf.Q, kf.H, kf.R = F, Q, H, R
    kf.x, kf.P = x0.reshape(4, 1).copy(), P0.copy()
    kf.update(z[0].reshape(2, 1))
    first_x, first_P = kf.x[:, 0].copy(), kf.P.copy()
    rest = [None if np.any(np.isnan(row)) else row.reshape(2, 1) for row in z[1:]]
    means, covs, _, _ = kf.batch_filter(rest)
    xf = np.vstack([first_x, means[:, :, 0]])
    Pf = np.concatenate([first_P[None], covs])
    xs, Ps, _, _ = kf.rts_smoother(xf[:, :, None], Pf)
    return xf, Pf, xs[:, :, 0], Ps


def test_matches_filterpy_without_inputs():
    rng = np.random.default_rng(3)
    _, z = _simulate(rng, 300)
    z[[40, 41, 200]] = np.nan  # missing rows: filterpy skips their update (z None)
    F, Q, H, R = _model()
    x0, P0 = np.zeros(4), np.diag([1.0, 1.0, 10.0, 0.1])
    ours = rts_smooth(F, Q, H, R, z, x0, P0)
    xf, Pf, xs, Ps = _filterpy(z, x0, P0)
    np.testing.assert_allclose(ours.x_filtered, xf, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ours.P_filtered, Pf, rtol=1e-9, atol=1e-15)
    # the smoother gain inverts the predicted covariance: round-off grows with its
    # condition number, so the smoothed covariances agree to eps * cond of each row's scale
    cond = max(np.linalg.cond(F @ P @ F.T + Q) for P in Pf)
    tol = 100 * np.finfo(float).eps * cond
    np.testing.assert_allclose(ours.x, xs, rtol=max(tol, 1e-9), atol=1e-12)
    scale = np.max(np.abs(Ps), axis=(1, 2))
    assert np.all(np.max(np.abs(ours.P - Ps), axis=(1, 2)) <= tol * scale)


def test_known_inputs_by_superposition():
    rng = np.random.default_rng(4)
    n = 250
    F, Q, H, R = _model()
    c = np.zeros((n, 4))
    c[:, 2] = 0.3 * np.sin(np.arange(n) * 0.05)  # a known acceleration input
    e = np.column_stack([np.zeros(n), 0.01 * np.cos(np.arange(n) * 0.1)])  # feedthrough
    _, z = _simulate(rng, n, c)
    z = z + e
    x0, P0 = np.zeros(4), np.diag([1.0, 1.0, 10.0, 0.1])
    with_inputs = rts_smooth(F, Q, H, R, z, x0, P0, c, e)
    # deterministic response from x = 0, then the residual measurements without inputs
    det = np.zeros((n, 4))
    for k in range(1, n):
        det[k] = F @ det[k - 1] + c[k - 1]
    residual = rts_smooth(F, Q, H, R, z - e - det @ H.T, x0, P0)
    np.testing.assert_allclose(with_inputs.x, det + residual.x, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(with_inputs.P, residual.P, rtol=1e-12, atol=1e-18)


def test_smoothing_beats_filtering_on_the_truth():
    # the smoother uses the future too: its error against the simulated truth must be
    # below the filter's (a property of RTS, not a tolerance)
    rng = np.random.default_rng(5)
    truth, z = _simulate(rng, 400)
    F, Q, H, R = _model()
    out = rts_smooth(F, Q, H, R, z, np.zeros(4), np.diag([1.0, 1.0, 10.0, 0.1]))
    err_s = np.sqrt(np.mean((out.x - truth)[50:] ** 2, axis=0))
    err_f = np.sqrt(np.mean((out.x_filtered - truth)[50:] ** 2, axis=0))
    assert np.all(err_s < err_f)


def test_not_positive_definite_is_an_error():
    F, Q, H, _ = _model()
    with pytest.raises(np.linalg.LinAlgError):
        rts_smooth(F, Q, H, -np.eye(2), np.zeros((3, 2)), np.zeros(4), np.zeros((4, 4)))
