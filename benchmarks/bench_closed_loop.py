"""Closed-loop speed against a bare stepSimulation loop of the same URDF, in one run.

    python benchmarks/bench_closed_loop.py [--seconds 10] [--repeat 3]

Prints the real-time factor (simulated s per wall s) of:
  bare    stepSimulation only (same world, same URDF, no torques, no readout)
  loop    twin.loop.simulate: true state, DLQR, motor model and torques every step
and their ratio. The machines are shared and noisy: quote the ratio, best of --repeat.
"""

from __future__ import annotations

import argparse
import json
import time

from twin.loop import simulate
from twin.params import Params
from twin.simulation import Simulation


def bare_rt_factor(params: Params, seconds: float) -> float:
    """Real-time factor of stepSimulation alone on the twin's world."""
    with Simulation(params) as sim:
        sim.reset()
        n = int(seconds / params.timing.physics_dt)
        start = time.perf_counter()
        for _ in range(n):
            sim.client.stepSimulation()
        return seconds / (time.perf_counter() - start)


def loop_rt_factor(params: Params, seconds: float) -> float:
    """Real-time factor of the full true-state closed loop (construction included)."""
    start = time.perf_counter()
    result = simulate(params, seconds=seconds, sensors="truth")
    return result.seconds / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    params = Params()
    bare = max(bare_rt_factor(params, args.seconds) for _ in range(args.repeat))
    loop = max(loop_rt_factor(params, args.seconds) for _ in range(args.repeat))
    print(json.dumps({
        "bare_rt_factor": round(bare, 1),
        "loop_rt_factor": round(loop, 1),
        "loop_over_bare": round(loop / bare, 3),
        "seconds": args.seconds,
    }))


if __name__ == "__main__":
    main()
