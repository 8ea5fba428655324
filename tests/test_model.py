"""The paper's chain (eqs. 20–38) and the derived model (eqs. 2–16)."""

import numpy as np
import pytest

from twin.model import (
    PAPER_GAMMA_PITCH,
    PAPER_GAMMA_ROLL,
    PAPER_K_PITCH,
    PAPER_K_ROLL,
    PAPER_PHI_PITCH,
    PAPER_PHI_ROLL,
    PITCH,
    ROLL,
    UnicycleDynamics,
    bryson_weights,
    closed_form_model,
    derived_model,
    design_lqr,
    paper_model,
)
from twin.params import Params


@pytest.fixture(scope="module")
def paper_design():
    return design_lqr(paper_model(), Params())


def test_zoh_of_published_model_matches_eqs_26_to_29(paper_design):
    # Printed to four decimals: agreement means |diff| <= half a unit of the last digit.
    phi, gamma = paper_design.discrete.Phi, paper_design.discrete.Gamma
    half_ulp = 0.5e-4 + 1e-12
    assert np.all(np.abs(phi[ROLL, ROLL] - PAPER_PHI_ROLL) <= half_ulp)
    assert np.all(np.abs(phi[PITCH, PITCH] - PAPER_PHI_PITCH) <= half_ulp)
    assert np.all(np.abs(gamma[ROLL, 0] - PAPER_GAMMA_ROLL) <= half_ulp)
    assert np.all(np.abs(gamma[PITCH, 1] - PAPER_GAMMA_PITCH) <= half_ulp)
    # Decoupled (eqs. 24-25): the off-diagonal blocks are exactly zero.
    assert np.all(phi[ROLL, PITCH] == 0) and np.all(gamma[ROLL, 1] == 0)


def test_bryson_weights_match_eq_36():
    q, r = bryson_weights(Params().lqr)
    # eq. 36 prints 0.0065, 14.5903, 0.01 (rounded): exact values 1/(118 rpm)^2, 1/(15 deg)^2.
    np.testing.assert_allclose(np.diag(q), [0.0065, 14.5903, 0.01] * 2, atol=5e-5)
    np.testing.assert_array_equal(r, np.eye(2))


def test_dlqr_reproduces_printed_pitch_gains(paper_design):
    # docs/paper-check.md: the pitch gains of eq. 38 reproduce to the third decimal.
    np.testing.assert_allclose(paper_design.K[1, PITCH], PAPER_K_PITCH, atol=5e-4)
    # Decoupled plant, decoupled gain (to Riccati-solver round-off).
    assert np.all(np.abs(paper_design.K[1, ROLL]) < 1e-10)
    assert np.all(np.abs(paper_design.K[0, PITCH]) < 1e-10)


def test_dlqr_does_not_reproduce_printed_roll_gains(paper_design):
    # The docs claim eq. 38's roll gains do not follow from eqs. 20 and 36-37: check it.
    k_roll = paper_design.K[0, ROLL]
    assert np.all(np.abs(k_roll - PAPER_K_ROLL) > 0.05)
    # ... nor from a rescaled R: the ratio K_roll/K_printed is not one common factor.
    ratio = k_roll / PAPER_K_ROLL
    assert ratio.max() - ratio.min() > 0.02


def test_published_open_loop_poles():
    # docs/paper-check.md: roll {-52.2, -4.43, +4.47}, pitch {-78.5, -4.22, +4.71}.
    ev = paper_model().eig.real
    np.testing.assert_allclose(ev, [-78.49, -52.16, -4.43, -4.22, 4.47, 4.71], atol=0.01)


def test_linearized_lagrangian_equals_closed_form():
    # Two independent derivations of the same consistent model: numerical linearization
    # of the nonlinear eqs. 2-16 vs the hand-derived closed form. Only float error apart.
    for r in (1e-12, 0.005, 0.02):
        p = Params().replace({"robot.rim_radius": r})
        d, c = derived_model(p), closed_form_model(p)
        np.testing.assert_allclose(d.A, c.A, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(d.B, c.B, rtol=1e-6, atol=1e-6)


def test_literal_pitch_equations_are_close_to_published():
    # docs/paper-check.md: eqs. 2-16 read literally with Table I give pitch within about 1-3 %.
    p = Params().replace({"robot.rim_radius": 1e-12})
    lit = derived_model(p, "paper")
    pub = paper_model()
    for i, j in [(3, 3), (3, 4), (3, 5), (5, 3), (5, 4), (5, 5)]:
        assert lit.A[i, j] == pytest.approx(pub.A[i, j], rel=0.03)
    for i in (3, 5):
        assert lit.B[i, 1] == pytest.approx(pub.B[i, 1], rel=0.03)


def test_literal_roll_equations_differ_by_about_twenty_percent():
    # docs/paper-check.md: roll entries are ~20 % off; the gravity entry most clearly.
    lit = derived_model(Params().replace({"robot.rim_radius": 1e-12}), "paper")
    pub = paper_model()
    assert 0.15 < lit.A[2, 1] / pub.A[2, 1] - 1 < 0.25


def test_rim_lowers_roll_gravity_by_g_m_r():
    # First order: the roll gravity term drops by g M_total r (docs/paper-check.md).
    p0 = Params().replace({"robot.rim_radius": 1e-12})
    p1 = Params().replace({"robot.rim_radius": 0.01})
    # B[φ̇, duty_rw] = -k_r / I_φ gives the roll inertia about the contact.
    inv_i_phi = -closed_form_model(p0).B[2, 0] / p0.motor_rw.duty_gain
    drop = (derived_model(p0).A[2, 1] - derived_model(p1).A[2, 1]) / inv_i_phi
    rb = p0.robot
    assert drop == pytest.approx(rb.gravity * rb.total_mass * 0.01, rel=1e-6)


def test_consistent_forces_put_no_motor_torque_on_roll():
    dyn = UnicycleDynamics(Params(), "consistent")
    q = dyn.generalized_forces(np.array([3.0, 0.5, 2.0, 0.1]), np.array([0.4, -0.2]))
    assert q[1] == 0.0
    assert q[2] == -q[3]  # the wheel torque and its reaction on the body


def test_upright_is_an_equilibrium():
    dyn = UnicycleDynamics(Params())
    np.testing.assert_allclose(dyn.state_derivative(np.zeros(6), np.zeros(2), np.zeros(2)), 0)


def test_committed_model_comparison_is_what_the_command_writes():
    # docs/model-comparison.md is generated by `twin model --markdown`: it must be current.
    from pathlib import Path

    from twin.model_report import comparison_markdown

    doc = Path(__file__).resolve().parent.parent / "docs" / "model-comparison.md"
    assert doc.read_text(encoding="utf-8") == comparison_markdown(Params())


@pytest.mark.parametrize("model", [paper_model(), derived_model(Params())],
                         ids=["paper", "derived"])
def test_dlqr_and_zoh_are_python_controls_and_scipys_bit_for_bit(model):
    # twin.model computes the DLQR with SciPy's DARE and the ZOH with one matrix
    # exponential, to keep python-control (over a second to import) off the run's path.
    # Both must be what python-control's dlqr and scipy.signal's cont2discrete give.
    import control
    from scipy.signal import cont2discrete

    from twin.model import dlqr_gain, zoh

    ts = Params().timing.control_dt
    phi, gamma = zoh(model.A, model.B, ts)
    phi_ref, gamma_ref, *_ = cont2discrete((model.A, model.B, np.eye(6), np.zeros((6, 2))),
                                           ts, method="zoh")
    assert np.array_equal(phi, phi_ref) and np.array_equal(gamma, gamma_ref)
    q, r = bryson_weights(Params().lqr)
    k_ref, _, _ = control.dlqr(phi, gamma, q, r)
    assert np.array_equal(dlqr_gain(phi, gamma, q, r), np.asarray(k_ref))
