"""Actuator non-idealities: dead-zone, PWM, delay, battery, backlash."""

import math

import numpy as np
import pytest

from twin.actuation import (
    BacklashTransmission,
    Battery,
    DelayLine,
    bridge_current,
    dead_zone,
    pwm_quantize,
)


def test_dead_zone_removes_band_and_shifts():
    d = dead_zone(np.array([0.05, -0.1, 0.5, -0.5]), 0.1)
    assert d == pytest.approx([0.0, 0.0, 0.4, -0.4])
    assert dead_zone(np.array([0.01]), 0.0)[0] == 0.01


def test_pwm_quantization_steps():
    # 8 bits: 255 steps per direction; 0.5 -> round(127.5)/255 (numpy rounds half to even).
    q = pwm_quantize(np.array([0.5, 0.001, -1.2]), 8)
    assert q == pytest.approx([128 / 255, 0.0, -1.0])


def test_delay_line():
    line = DelayLine(2, np.zeros(2))
    outs = [line.push(np.array([k, -k])) for k in range(1, 5)]
    assert [o[0] for o in outs] == [0.0, 0.0, 1.0, 2.0]


def test_battery_constant_and_sag():
    assert Battery("constant", 12.0, 2200, 0.05, 0.9).step(10.0, 1.0) == 12.0
    b = Battery("lipo3s", 12.0, 2200, 0.05, 1.0)
    assert b.open_circuit() == pytest.approx(12.6)  # 3 x 4.20 V full cell
    v = b.step(10.0, 0.01)
    # Closed form: V = 3 OCV(SoC) - R I; 10 A for 10 ms barely moves the SoC.
    assert v == pytest.approx(12.6 - 0.5, abs=0.01)
    # Drawing 0.1 of 2200 mAh: SoC 0.9.
    b.step(220.0 * 3.6 / 1.0, 1.0)
    assert b.soc == pytest.approx(0.9, abs=1e-4)  # minus the first 10 ms draw


def test_bridge_current():
    # Stalled motor, full duty: i = V/R, drawn fully from the battery.
    assert bridge_current(1.0, 12.0, 0.9454, 0.6, 0.0) == pytest.approx(20.0)
    assert bridge_current(0.5, 12.0, 0.9454, 0.6, 0.0) == pytest.approx(5.0)


def test_backlash_decouples_inside_the_band():
    # With the joint held, a motor torque spins the free rotor: no joint torque until the
    # rotor has crossed half the band (analytic: t = sqrt(2 J h / τ)).
    band = math.radians(2.0)
    tr = BacklashTransmission(band, 1e-3, 300.0, 0.5)
    tau, dt = 0.2, 1e-4
    t_free = math.sqrt(2 * 1e-3 * (band / 2) / tau)
    t = 0.0
    while t < 0.9 * t_free:
        assert tr.step(tau, 0.0, 0.0, dt) == 0.0
        t += dt
    while not tr.engaged(0.0):
        tr.step(tau, 0.0, 0.0, dt)
        t += dt
    assert t == pytest.approx(t_free, rel=0.05)
    for _ in range(5000):
        out = tr.step(tau, 0.0, 0.0, dt)
    assert out == pytest.approx(tau, rel=1e-3)  # engaged and settled: torque passes


def test_backlash_reversal_crosses_the_band_with_zero_torque():
    tr = BacklashTransmission(math.radians(4.0), 1e-3, 300.0, 0.5)
    for _ in range(3000):
        tr.step(0.3, 0.0, 0.0, 1e-3)
    assert tr.torque > 0.0
    outs = [tr.step(-0.3, 0.0, 0.0, 1e-3) for _ in range(30)]
    # Right after reversal the rotor leaves the + flank and travels freely.
    assert any(o == 0.0 for o in outs) and all(o >= 0.0 for o in outs[:5])
