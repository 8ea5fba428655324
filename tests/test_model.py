"""The paper's chain (eqs. 20–38) and the derived model (eqs. 2–16)."""

import numpy as np
import pytest

from twin.controllers import bryson_weights, design_lqr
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
    closed_form_model,
    derived_model,
    paper_model,
)
from twin.params import Params
from twin.runlog import STATE_NAMES


def block(m, rows, cols):
    """The entries of ``m`` for two axes' states (an Axis for states, an int for an input)."""
    r = rows.indices
    c = cols if isinstance(cols, int) else cols.indices
    return m[np.ix_(r, c)] if not isinstance(cols, int) else m[r, c]


def entry(m, row: str, col: str) -> float:
    return m[STATE_NAMES.index(row), STATE_NAMES.index(col)]


@pytest.fixture(scope="module")
def paper_design():
    return design_lqr(paper_model(), Params())


def test_zoh_of_published_model_matches_eqs_26_to_29(paper_design):
    # Printed to four decimals: agreement means |diff| <= half a unit of the last digit.
    phi, gamma = paper_design.discrete.Phi, paper_design.discrete.Gamma
    half_ulp = 0.5e-4 + 1e-12
    assert np.all(np.abs(block(phi, ROLL, ROLL) - PAPER_PHI_ROLL) <= half_ulp)
    assert np.all(np.abs(block(phi, PITCH, PITCH) - PAPER_PHI_PITCH) <= half_ulp)
    assert np.all(np.abs(block(gamma, ROLL, ROLL.input_index) - PAPER_GAMMA_ROLL) <= half_ulp)
    assert np.all(np.abs(block(gamma, PITCH, PITCH.input_index) - PAPER_GAMMA_PITCH) <= half_ulp)
    # Decoupled (eqs. 24-25): the off-diagonal blocks are exactly zero.
    assert np.all(block(phi, ROLL, PITCH) == 0)
    assert np.all(block(gamma, ROLL, PITCH.input_index) == 0)


def test_bryson_weights_match_eq_36():
    q, r = bryson_weights(Params().lqr)
    # eq. 36 prints 0.0065, 14.5903, 0.01 (rounded): exact values 1/(118 rpm)^2, 1/(15 deg)^2.
    np.testing.assert_allclose(np.diag(q), [0.0065, 14.5903, 0.01] * 2, atol=5e-5)
    np.testing.assert_array_equal(r, np.eye(2))


def test_dlqr_reproduces_printed_pitch_gains(paper_design):
    # docs/paper-check.md: the pitch gains of eq. 38 reproduce to the third decimal.
    np.testing.assert_allclose(paper_design.K[PITCH.input_index, PITCH.indices], PAPER_K_PITCH,
                               atol=5e-4)
    # Decoupled plant, decoupled gain (to Riccati-solver round-off).
    assert np.all(np.abs(paper_design.K[PITCH.input_index, ROLL.indices]) < 1e-10)
    assert np.all(np.abs(paper_design.K[ROLL.input_index, PITCH.indices]) < 1e-10)


def test_dlqr_does_not_reproduce_printed_roll_gains(paper_design):
    # The docs claim eq. 38's roll gains do not follow from eqs. 20 and 36-37: check it.
    k_roll = paper_design.K[ROLL.input_index, ROLL.indices]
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
    for row in ("wheel_speed", "pitch_rate"):  # the two dynamic rows of the pitch axis
        for col in PITCH.states:
            assert entry(lit.A, row, col) == pytest.approx(entry(pub.A, row, col), rel=0.03)
        assert lit.b(row, "duty_wheel") == pytest.approx(pub.b(row, "duty_wheel"), rel=0.03)


def test_literal_roll_equations_differ_by_about_twenty_percent():
    # docs/paper-check.md: roll entries are ~20 % off; the gravity entry most clearly.
    lit = derived_model(Params().replace({"robot.rim_radius": 1e-12}), "paper")
    pub = paper_model()
    assert 0.15 < entry(lit.A, "roll_rate", "roll") / entry(pub.A, "roll_rate", "roll") - 1 < 0.25


def test_rim_lowers_roll_gravity_by_g_m_r():
    # First order: the roll gravity term drops by g M_total r (docs/paper-check.md).
    p0 = Params().replace({"robot.rim_radius": 1e-12})
    p1 = Params().replace({"robot.rim_radius": 0.01})
    # B[φ̇, duty_rw] = -k_r / I_φ gives the roll inertia about the contact.
    inv_i_phi = -closed_form_model(p0).b("roll_rate", "duty_rw") / p0.motor_rw.duty_gain
    drop = (entry(derived_model(p0).A, "roll_rate", "roll")
            - entry(derived_model(p1).A, "roll_rate", "roll")) / inv_i_phi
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
    # twin.controllers computes the DLQR with SciPy's DARE and the ZOH with one matrix
    # exponential, to keep python-control (over a second to import) off the run's path.
    # Both must be what python-control's dlqr and scipy.signal's cont2discrete give.
    import control
    from scipy.signal import cont2discrete

    from twin.controllers import dlqr, serial_blas, zoh

    ts = Params().timing.control_dt
    phi, gamma = zoh(model.A, model.B, ts)
    phi_ref, gamma_ref, *_ = cont2discrete((model.A, model.B, np.eye(6), np.zeros((6, 2))),
                                           ts, method="zoh")
    assert np.array_equal(phi, phi_ref) and np.array_equal(gamma, gamma_ref)
    q, r = bryson_weights(Params().lqr)
    # dlqr runs BLAS on one thread (twin.controllers.serial_blas); a multithreaded BLAS
    # sums in another order and changes the last bits of the near-zero cross terms, so
    # the reference runs on one thread too.
    with serial_blas():
        k_ref, p_ref, _ = control.dlqr(phi, gamma, q, r)
    k, p = dlqr(phi, gamma, q, r)
    assert np.array_equal(k, np.asarray(k_ref)) and np.array_equal(p, np.asarray(p_ref))
