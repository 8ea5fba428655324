"""Uncertainty and identifiability of a least-squares fit over plant-replay windows.

Pure linear algebra on the fit's Jacobian ``J`` (rows: every residual of every window,
window by window; columns: the free parameters in the optimizer's scaled units) and
residuals ``r`` at the optimum; :mod:`telemetry.fit` calls it.

* :func:`hac_covariance`: the sandwich ``A⁻¹ S A⁻¹`` with ``A = JᵀJ`` and ``S`` the
  covariance of the per-window scores ``g_w = J_wᵀ r_w``, summed with a Bartlett weight
  ``1 - |t_i - t_j| / T`` over window pairs closer than ``T`` in time (Newey & West,
  "A simple, positive semi-definite, heteroskedasticity and autocorrelation consistent
  covariance matrix", Econometrica 55, 1987). Residuals of nearby windows correlate
  (the logged state's error, e.g. the onboard estimate's lag, drifts slowly), which a
  plain cluster sandwich over single windows ignores.
* :func:`consider_covariance`: what the parameters that are *not* free contribute. A held
  parameter ``β`` known to ±σ moves the optimum by ``-A⁻¹ Jᵀ J_β δβ``; its covariance is
  that sensitivity times σ² (a "consider" covariance, Schmidt's consider parameters);
  held parameters estimated together (another fit's covariance Σ) give ``S Σ Sᵀ``.
* :func:`subset_estimate`: the optimum of a subset of windows by one Gauss–Newton step
  from the full optimum (no new simulation), to compare window sets.
* :func:`identifiability`: correlation matrix of the free parameters from ``A⁻¹`` and
  the condition number of ``J`` with unit-norm columns (independent of units).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _window_blocks(r: np.ndarray, n_windows: int) -> int:
    if n_windows <= 0 or len(r) % n_windows:
        raise ValueError(f"{len(r)} residuals do not split into {n_windows} windows")
    return len(r) // n_windows


def scores(jac: np.ndarray, r: np.ndarray, n_windows: int) -> np.ndarray:
    """Per-window scores ``J_wᵀ r_w``, (W, P)."""
    per = _window_blocks(r, n_windows)
    return np.einsum("wkp,wk->wp", jac.reshape(n_windows, per, -1), r.reshape(n_windows, per))


def hac_covariance(jac: np.ndarray, r: np.ndarray, times_s: np.ndarray,
                   bandwidth_s: float) -> np.ndarray:
    """Sandwich covariance with time-correlated window scores (module docstring).

    Parameters
    ----------
    jac, r
        Jacobian (N, P) and residuals (N,) at the optimum, window by window.
    times_s
        Each window's start time [s], (W,).
    bandwidth_s
        Bartlett kernel width T [s]: window pairs closer than this are correlated.
    """
    n_w = len(times_s)
    g = scores(jac, r, n_w)
    dt = np.abs(times_s[:, None] - times_s[None, :])
    weight = np.clip(1.0 - dt / bandwidth_s, 0.0, None) if bandwidth_s > 0 else np.eye(n_w)
    meat = g.T @ weight @ g * n_w / max(1, n_w - 1)
    # irregular window times do not guarantee a PSD kernel: clip negative eigenvalues
    vals, vecs = np.linalg.eigh(0.5 * (meat + meat.T))
    meat = (vecs * np.clip(vals, 0.0, None)) @ vecs.T
    a_inv = np.linalg.pinv(jac.T @ jac)
    return a_inv @ meat @ a_inv


def consider_sensitivity(jac: np.ndarray, jac_held: np.ndarray) -> np.ndarray:
    """``S = A⁻¹ Jᵀ J_β`` (P, Q): a held parameter's error δβ moves the optimum by
    ``-S δβ`` (module docstring); ``jac_held`` (N, Q) is d r / d β."""
    return np.linalg.pinv(jac.T @ jac) @ jac.T @ jac_held


def consider_covariance(jac: np.ndarray, jac_held: np.ndarray, sd_held: np.ndarray
                        ) -> np.ndarray:
    """Covariance of the free parameters from held ones (module docstring):
    ``S diag(sd²) Sᵀ`` for independent held parameters known to ``sd_held`` (Q,), or
    ``S Σ Sᵀ`` when ``sd_held`` is their (Q, Q) covariance Σ (held parameters estimated
    together, e.g. by another fit); ``jac_held`` (N, Q) is d r / d β in the units of
    ``sd_held``."""
    if jac_held.shape[1] == 0:
        return np.zeros((jac.shape[1], jac.shape[1]))
    sens = consider_sensitivity(jac, jac_held)  # (P, Q)
    if np.ndim(sd_held) == 2:
        return sens @ sd_held @ sens.T
    return (sens * sd_held**2) @ sens.T


def subset_estimate(jac: np.ndarray, r: np.ndarray, n_windows: int, keep: np.ndarray
                    ) -> np.ndarray:
    """Change of the optimum [scaled units] when only windows ``keep`` (bool, (W,)) are
    fitted: one Gauss–Newton step, ``-(J_kᵀ J_k)⁻¹ J_kᵀ r_k``."""
    per = _window_blocks(r, n_windows)
    rows = np.repeat(keep, per)
    jk, rk = jac[rows], r[rows]
    return -np.linalg.pinv(jk.T @ jk) @ jk.T @ rk


@dataclass(frozen=True)
class Identifiability:
    """How well the log determines the free parameters."""

    correlation: np.ndarray
    """Correlation matrix of the estimates the design allows, (P, P)."""
    condition_number: float
    """Largest over smallest singular value of J with unit-norm columns (1: orthogonal
    effects; large: some combination of parameters hardly changes the prediction)."""
    column_norms: np.ndarray
    """‖J_i‖ per parameter: how much the prediction moves per scaled unit."""


def identifiability(jac: np.ndarray) -> Identifiability:
    """Correlation and condition of the design ``jac`` (module docstring)."""
    norms = np.linalg.norm(jac, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    sv = np.linalg.svd(jac / safe, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if len(sv) and sv[-1] > 0 else float("inf")
    cov = np.linalg.pinv(jac.T @ jac)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    sd = np.where(sd > 0, sd, 1.0)
    corr = np.clip(cov / np.outer(sd, sd), -1.0, 1.0)
    return Identifiability(corr, cond, norms)
