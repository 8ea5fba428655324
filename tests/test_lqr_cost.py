"""The designed DLQR gain is optimal: its closed-loop cost equals x₀ᵀ P x₀ (dm_control's test).

For ``x[n+1] = Φ x[n] + Γ u[n]`` and ``u = −K x``, the cost
``J = Σ_{n≥0} x[n]ᵀ Q x[n] + u[n]ᵀ R u[n]`` of the optimal K is ``x₀ᵀ P x₀``, with P the
stabilizing solution of the discrete algebraic Riccati equation (the LQR's closed form;
any other stabilizing gain costs strictly more). P here comes from SciPy's DARE solver,
the gain from the twin's design chain (ZOH at the control period, Bryson weights, DLQR),
and the cost from rolling the closed loop out, so the test checks that the twin's K is
the optimum of the Q and R it states, not just some stabilizing gain.

The initial state is the paper's scenario (Sec. V): φ0 = −5°, ψ0 = +5°, at rest.
"""

import numpy as np
import pytest
import scipy.linalg

from twin.controllers import design_lqr
from twin.model import derived_model, paper_model
from twin.params import Params
from twin.runlog import STATE_NAMES


def _paper_initial_state() -> np.ndarray:
    x0 = np.zeros(len(STATE_NAMES))
    x0[STATE_NAMES.index("roll")] = np.deg2rad(-5.0)
    x0[STATE_NAMES.index("pitch")] = np.deg2rad(5.0)
    return x0


def _rolled_out_cost(phi, gamma, k, q, r, x0, steps):
    x, cost = x0.copy(), 0.0
    for _ in range(steps):
        u = -k @ x
        cost += x @ q @ x + u @ r @ u
        x = phi @ x + gamma @ u
    return cost, x


@pytest.mark.parametrize("model", [derived_model(), paper_model()], ids=lambda m: m.name)
def test_closed_loop_cost_equals_the_riccati_value(model):
    design = design_lqr(model, Params())
    phi, gamma = design.discrete.Phi, design.discrete.Gamma
    p = scipy.linalg.solve_discrete_are(phi, gamma, design.Q, design.R)
    assert np.array_equal(design.P, p)  # the design's own P is this one
    x0 = _paper_initial_state()
    # 3000 steps (30 s): the slowest closed-loop pole has |λ| < 0.99 for both models, so
    # the tail left out is below 0.99^6000 ≈ 6e-27 of the cost.
    cost, x_end = _rolled_out_cost(phi, gamma, design.K, design.Q, design.R, x0, 3000)
    assert np.max(np.abs(np.linalg.eigvals(phi - gamma @ design.K))) < 0.99
    assert np.linalg.norm(x_end) < 1e-10
    # Tolerance: the DARE residual and 3000 rounded sums, far below 1e-9 relative.
    assert cost == pytest.approx(float(x0 @ p @ x0), rel=1e-9)
    # And it is the optimum: a 5 % different gain costs measurably more.
    worse, _ = _rolled_out_cost(phi, gamma, 1.05 * design.K, design.Q, design.R, x0, 3000)
    assert worse > cost * (1 + 1e-6)
