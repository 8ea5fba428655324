"""Wilson score interval against Newcombe (1998), Table I, method 3 (Wilson, no c.c.)."""

import math

import pytest

from twin.study.stats import wilson_interval


@pytest.mark.parametrize(("k", "n", "low", "high"), [
    # Newcombe, "Two-sided confidence intervals for the single proportion", Stat. Med.
    # 17 (1998) 857-872, Table I, method 3, printed to four decimals
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0, 0.1611),
    (1, 29, 0.0061, 0.1718),
])
def test_matches_newcombe_table(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=1e-4) and hi == pytest.approx(high, abs=1e-4)


def test_closed_forms_at_the_ends():
    # k = n: lower bound n / (n + z²); k = 0: upper bound z² / (n + z²) (from the formula)
    z2 = 1.959963984540054**2
    assert wilson_interval(8, 8) == pytest.approx((8 / (8 + z2), 1.0))
    assert wilson_interval(0, 8) == pytest.approx((0.0, z2 / (8 + z2)))
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
