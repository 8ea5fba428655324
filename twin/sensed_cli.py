"""``twin simulate``'s sensor, controller and scenario options (parsing only; the loop is
imported when a run starts)."""

from __future__ import annotations

import argparse
from typing import Any

from twin.params import Params

CONTROLLER_CHOICES = ("lqr", "pid", "survey-lqr")
SENSOR_CHOICES = ("gy86", "ideal")


def add_sensed_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--controller``, ``--sensors`` and ``--scenario`` to ``twin simulate``."""
    parser.add_argument("--controller", choices=CONTROLLER_CHOICES, default="lqr",
                        help="lqr: the paper's DLQR (default); pid, survey-lqr: the survey's")
    parser.add_argument("--sensors", choices=SENSOR_CHOICES, default="gy86",
                        help="gy86: MPU-6050 and encoder models (default); ideal: exact readings")
    parser.add_argument("--scenario", metavar="FILE.toml",
                        help="initial condition and impulses (examples/scenarios/); "
                             "its [initial] replaces --roll0/--pitch0, its duration --seconds")


def simulate_from_args(params: Params, args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """Run the sensed loop for parsed arguments; (RunResult, extra summary keys)."""
    import math

    from twin.scenario import Initial, Scenario, load_scenario
    from twin.sensed_loop import estimator_rms_deg, simulate_sensed

    if args.scenario:
        scenario = load_scenario(args.scenario)
    else:
        scenario = Scenario(name="initial-tilt", initial=Initial(
            roll=math.radians(args.roll0), pitch=math.radians(args.pitch0)))
    seconds = scenario.duration if scenario.duration is not None else args.seconds
    result = simulate_sensed(params, seconds=seconds, controller=args.controller,
                             sensors=args.sensors, seed=args.seed, scenario=scenario)
    extra = {
        "controller": args.controller,
        "seed": args.seed,
        "sensors": args.sensors,
        "scenario": scenario.name,
        "estimator_rms_deg": estimator_rms_deg(result.rows) if len(result.rows) else
        {"roll": None, "pitch": None},
    }
    return result, extra
