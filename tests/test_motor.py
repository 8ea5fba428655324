"""The motor model's one-call form agrees with the reference functions bit for bit."""

from __future__ import annotations

import itertools
import math

import pytest

from twin.motor import DriveTorques, DutyFilter, motor_torque
from twin.params import Params


def same(a: float, b: float) -> bool:
    """Equal bit for bit: the same value and sign, or both NaN."""
    return (a == b and math.copysign(1.0, a) == math.copysign(1.0, b)) or (
        math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("wheel_cutoff", [0.0, 45.0])
def test_drive_torques_match_filter_and_motor_torque_exactly(wheel_cutoff: float) -> None:
    # The loop's one-call form against the reference pieces: each motor's duty through
    # its DutyFilter (the reaction wheel's eq. 1 low-pass; the wheel's pass-through, or a
    # low-pass too), then motor_torque; the filters carry state from call to call.
    p = Params().replace({"motor_wheel.lpf_cutoff": wheel_cutoff})
    dt = p.timing.physics_dt
    duties = (-1.5, -1.0, -0.37, -0.0, 0.0, 1e-9, 0.2, 0.999, 1.0, 2.0)
    speeds = (-400.0, -13.3, -1e-6, 0.0, 0.7, 25.0, 300.0, math.nan)
    volts = (9.0, 11.1, 12.0, 12.6)
    drive = DriveTorques(p.motor_rw, p.motor_wheel, dt)
    filters = (DutyFilter(p.motor_rw.lpf_cutoff, dt), DutyFilter(wheel_cutoff, dt))
    for d, w, v in itertools.product(duties, speeds, volts):
        fast = drive(d, -0.5 * d, w, -w, v)
        reference = (motor_torque(p.motor_rw, filters[0](d), w, v),
                     motor_torque(p.motor_wheel, filters[1](-0.5 * d), -w, v))
        assert same(fast[0], reference[0]) and same(fast[1], reference[1]), (d, w, v)
    nan = drive(math.nan, math.nan, 0.0, 0.0, 12.0)
    assert same(nan[0], motor_torque(p.motor_rw, filters[0](math.nan), 0.0, 12.0))
    assert same(nan[1], motor_torque(p.motor_wheel, filters[1](math.nan), 0.0, 12.0))
