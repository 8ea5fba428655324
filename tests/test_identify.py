"""The PyBullet twin's own linear model agrees with the derived one."""

import numpy as np
import pytest

from twin.identify import identified_model
from twin.model import derived_model
from twin.params import Params

# Dominant entries: gravity, motor gain and back-EMF terms of both axes.
DOMINANT_A = [(0, 0), (0, 1), (2, 0), (2, 1), (3, 3), (3, 4), (3, 5), (5, 3), (5, 4), (5, 5)]
DOMINANT_B = [(0, 0), (2, 0), (3, 1), (5, 1)]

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
    for i, j in DOMINANT_A:
        assert ident.A[i, j] == pytest.approx(derived.A[i, j], rel=REL_TOL), (i, j)
    for i, j in DOMINANT_B:
        assert ident.B[i, j] == pytest.approx(derived.B[i, j], rel=REL_TOL), (i, j)


def test_unstable_eigenvalues_agree(models):
    ident, derived = models
    unstable_i = np.sort(ident.eig.real[ident.eig.real > 0])
    unstable_d = np.sort(derived.eig.real[derived.eig.real > 0])
    assert len(unstable_i) == len(unstable_d) == 2
    np.testing.assert_allclose(unstable_i, unstable_d, rtol=REL_TOL)


def test_roll_and_pitch_decouple_at_upright(models):
    ident, _ = models
    assert np.max(np.abs(ident.A[0:3, 3:6])) < 1e-3
    assert np.max(np.abs(ident.A[3:6, 0:3])) < 1e-3


def test_identification_sees_the_rim():
    # A wider rim lowers the roll gravity term in PyBullet too (g M r, docs/paper-check.md).
    small = identified_model(Params().replace({"robot.rim_radius": 0.002}))
    large = identified_model(Params().replace({"robot.rim_radius": 0.02}))
    assert large.A[2, 1] < small.A[2, 1] * 0.95
