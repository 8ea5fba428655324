"""The motor model's fast form agrees with the reference function bit for bit."""

from __future__ import annotations

import itertools
import math

from twin.motor import MotorLaw, motor_torque
from twin.params import Params


def test_motor_law_matches_motor_torque_exactly() -> None:
    p = Params()
    duties = (-1.5, -1.0, -0.37, -0.0, 0.0, 1e-9, 0.2, 0.999, 1.0, 2.0, math.nan)
    speeds = (-400.0, -13.3, -1e-6, 0.0, 0.7, 25.0, 300.0, math.nan)
    volts = (9.0, 11.1, 12.0, 12.6)
    for motor in (p.motor_rw, p.motor_wheel):
        law = MotorLaw(motor)
        for d, w, v in itertools.product(duties, speeds, volts):
            fast, reference = law(d, w, v), motor_torque(motor, d, w, v)
            assert math.copysign(1.0, fast) == math.copysign(1.0, reference)
            assert fast == reference or (math.isnan(fast) and math.isnan(reference))
