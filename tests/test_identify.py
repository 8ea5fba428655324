"""The PyBullet twin's own linear model agrees with the derived one."""

import numpy as np
import pytest

from twin.identify import identified_model
from twin.model import PITCH, ROLL, derived_model
from twin.params import Params

# Dominant entries (row state, column state or input): gravity, motor gain and back-EMF
# terms of both axes.
DOMINANT_A = [("rw_speed", "rw_speed"), ("rw_speed", "roll"), ("roll_rate", "rw_speed"),
              ("roll_rate", "roll"), *(("wheel_speed", s) for s in PITCH.states),
              *(("pitch_rate", s) for s in PITCH.states)]
DOMINANT_B = [("rw_speed", "duty_rw"), ("roll_rate", "duty_rw"),
              ("wheel_speed", "duty_wheel"), ("pitch_rate", "duty_wheel")]

# Tolerance: 2 %. Sources of disagreement are real but small: one-step finite
# differences see the fast poles (|λ| dt ≈ 0.08) only through the semi-implicit Euler
# step, and the contact is soft (~10 µm). Observed agreement is better than 0.1 %.
REL_TOL = 0.02


@pytest.fixture(scope="module", params=[0.005, 0.015])
def models(request):
    p = Params().replace({"robot.rim_radius": request.param})
    return identified_model(p), derived_model(p)


def test_dominant_entries_agree(models):
    ident, derived = models
    at = ident.states.index
    for row, col in DOMINANT_A:
        assert ident.A[at(row), at(col)] == pytest.approx(derived.A[at(row), at(col)],
                                                          rel=REL_TOL), (row, col)
    for row, name in DOMINANT_B:
        assert ident.b(row, name) == pytest.approx(derived.b(row, name), rel=REL_TOL), (row, name)


def test_unstable_eigenvalues_agree(models):
    ident, derived = models
    unstable_i = np.sort(ident.eig.real[ident.eig.real > 0])
    unstable_d = np.sort(derived.eig.real[derived.eig.real > 0])
    assert len(unstable_i) == len(unstable_d) == 2
    np.testing.assert_allclose(unstable_i, unstable_d, rtol=REL_TOL)


def test_roll_and_pitch_decouple_at_upright(models):
    ident, _ = models
    # Measured: exactly 0 (the joint axes are orthogonal at upright). The bound, 1e-3
    # against entries of order 1-150 (DOMINANT_A), leaves room for finite-difference
    # noise, far below any physical coupling.
    assert np.max(np.abs(ident.A[np.ix_(ROLL.indices, PITCH.indices)])) < 1e-3
    assert np.max(np.abs(ident.A[np.ix_(PITCH.indices, ROLL.indices)])) < 1e-3


def test_identification_sees_the_rim():
    # A wider rim lowers the roll gravity term in PyBullet too (g M r, docs/paper-check.md).
    small = identified_model(Params().replace({"robot.rim_radius": 0.002}))
    large = identified_model(Params().replace({"robot.rim_radius": 0.02}))
    assert large.A[2, 1] < small.A[2, 1] * 0.95
