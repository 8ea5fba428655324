"""Real-time factor of the closed loop with sensors and estimator, against a bare
``stepSimulation`` loop of the same URDF, measured in the same run.

    /tmp/venv/bin/python benchmarks/bench_closed_loop_sensors.py [--seconds 10] [--repeat 3]

Prints one JSON object: simulated seconds per wall second for the bare physics loop
and for the full loop (sensors -> estimator -> LQR -> motor model -> physics), best of
``--repeat``, and their ratio (full / bare).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from twin.loop import simulate
from twin.params import Params
from twin.scenario import Initial, Scenario
from twin.simulation import Simulation


def bare_rt(params: Params, seconds: float) -> float:
    """Sim seconds per wall second of ``stepSimulation`` alone, same URDF and settings."""
    sim = Simulation(params)
    sim.reset()
    n = round(seconds / params.timing.physics_dt)
    step = sim.client.stepSimulation
    start = time.perf_counter()
    for _ in range(n):
        step()
    wall = time.perf_counter() - start
    sim.close()
    return seconds / wall


def full_rt(params: Params, seconds: float) -> float:
    """Sim seconds per wall second of the sensed closed loop (paper scenario, LQR)."""
    sc = Scenario(initial=Initial(roll=np.radians(-5.0), pitch=np.radians(5.0)))
    r = simulate(params, seconds=seconds, seed=0, scenario=sc)
    return r.seconds / r.wall_seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    params = Params()
    bare = max(bare_rt(params, args.seconds) for _ in range(args.repeat))
    full = max(full_rt(params, args.seconds) for _ in range(args.repeat))
    print(json.dumps({"bare_step_rt_factor": round(bare, 1), "full_loop_rt_factor": round(full, 1),
                      "ratio_full_over_bare": round(full / bare, 3), "seconds": args.seconds}))


if __name__ == "__main__":
    main()
