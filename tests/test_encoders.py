"""Encoder counts and the backward-Euler + low-pass speed."""

import math

import pytest

from twin.encoders import SpeedEstimator, encoder_count


def test_counts_floor_of_angle():
    assert encoder_count(2 * math.pi * 1.0001, 1320) == 1320
    assert encoder_count(-1e-9, 1320) == -1
    assert encoder_count(2 * math.pi / 1320 * 0.999, 1320) == 0


def test_speed_converges_to_constant_speed_within_one_count():
    # Constant 5 rad/s: the backward difference averages to the true speed; the filter's
    # steady state is the mean; one count per Ts is the resolution 2π/(N Ts) = 0.476 rad/s.
    n, ts, w = 1320, 0.01, 5.0
    est = SpeedEstimator(n, ts, 10.0)
    speeds = [est.update(encoder_count(w * k * ts, n)) for k in range(300)]
    assert sum(speeds[-100:]) / 100 == pytest.approx(w, abs=0.02)
    assert max(abs(s - w) for s in speeds[-100:]) < 2 * math.pi / (n * ts)


def test_low_pass_is_first_order():
    # A speed step seen exactly (huge N): after k samples 1 - a^k, a = exp(-2π fc Ts).
    n, ts, fc = 1 << 30, 0.01, 5.0
    est = SpeedEstimator(n, ts, fc)
    est.update(0)
    a = math.exp(-2 * math.pi * fc * ts)
    for k in range(1, 6):
        s = est.update(encoder_count(1.0 * k * ts, n))
        assert s == pytest.approx(1 - a**k, rel=1e-6)
