"""Closed-loop speed against bare PyBullet stepping of the same URDF, measured in one run.

    PYTHONPATH=. python benchmarks/bench_closed_loop.py [--seconds 10] [--repeat 3]

Prints one JSON object with the real-time factor (simulated s per wall s, best of
``--repeat``) of:

``bare``
    ``stepSimulation`` alone, the robot released upright with no torque (it stays up for
    a few seconds, then falls: less contact work than a balancing run).
``replay``
    ``stepSimulation`` plus one ``setJointMotorControlArray`` per step, replaying the
    joint torques a true-state run applied, from the same initial state. PyBullet is
    deterministic, so this reproduces that run's motion exactly (checked): the same
    physics work with none of the twin's Python. This is the fair baseline.
``truth``, ``gy86``
    ``twin.loop.simulate`` with the controller on the true state, and with GY-86 sensors
    and the Kalman estimator (construction, calibration and warm-up included).

and the ratios of each loop to ``replay`` and to ``bare``. Quote ratios: the machines are
shared and noisy.
"""

from __future__ import annotations

import argparse
import functools
import json
import time

import numpy as np
import pybullet

from twin.loop import ClosedLoop, paper_scenario, simulate
from twin.params import Params
from twin.simulation import Simulation


def recorded_torques(params: Params, seconds: float) -> tuple[list[tuple[float, float]],
                                                                np.ndarray]:
    """The per-physics-step joint torques of a true-state run, and its final state."""
    loop = ClosedLoop(params, sensors="truth", scenario=paper_scenario())
    torques: list[tuple[float, float]] = []
    apply = loop.sim.apply_joint_torques

    def record(tau_rw: float, tau_wheel: float) -> None:
        torques.append((tau_rw, tau_wheel))
        apply(tau_rw, tau_wheel)

    loop.sim.apply_joint_torques = record  # type: ignore[method-assign]
    for _ in range(round(seconds / params.timing.control_dt)):
        loop.step()
    final = loop.sim.true_state()
    loop.close()
    return torques, final


def replay_rt_factor(params: Params, torques: list[tuple[float, float]],
                     expected_final: np.ndarray) -> float:
    """Real-time factor of stepping while replaying ``torques`` open loop."""
    with Simulation(params) as sim:
        sim.reset(paper_scenario().initial_state())
        cid = sim.client._client
        joints = [sim.joints["reaction_wheel_joint"], sim.joints["wheel_joint"]]
        step = functools.partial(pybullet.stepSimulation, physicsClientId=cid)
        set_torques = functools.partial(pybullet.setJointMotorControlArray, sim.robot, joints,
                                        pybullet.TORQUE_CONTROL, physicsClientId=cid)
        start = time.perf_counter()
        for tau_rw, tau_wheel in torques:
            # wheel_joint's sign is flipped in the URDF (see twin.urdf), as Simulation does
            set_torques(forces=(tau_rw, -tau_wheel))
            step()
        wall = time.perf_counter() - start
        sim.step_count = len(torques)
        if not np.array_equal(sim.true_state(), expected_final):
            raise RuntimeError("the torque replay did not reproduce the run: not the same work")
    return len(torques) * params.timing.physics_dt / wall


def bare_rt_factor(params: Params, seconds: float) -> float:
    """Real-time factor of stepSimulation alone, robot released upright."""
    with Simulation(params) as sim:
        sim.reset()
        step = functools.partial(pybullet.stepSimulation, physicsClientId=sim.client._client)
        n = round(seconds / params.timing.physics_dt)
        start = time.perf_counter()
        for _ in range(n):
            step()
        return seconds / (time.perf_counter() - start)


def loop_rt_factor(params: Params, seconds: float, sensors: str) -> float:
    """Real-time factor of ``twin.loop.simulate`` (construction included)."""
    start = time.perf_counter()
    result = simulate(params, seconds=seconds, sensors=sensors)
    return result.seconds / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    params = Params()
    torques, final = recorded_torques(params, args.seconds)
    rt = {
        "bare": max(bare_rt_factor(params, args.seconds) for _ in range(args.repeat)),
        "replay": max(replay_rt_factor(params, torques, final) for _ in range(args.repeat)),
        "truth": max(loop_rt_factor(params, args.seconds, "truth")
                     for _ in range(args.repeat)),
        "gy86": max(loop_rt_factor(params, args.seconds, "gy86")
                    for _ in range(args.repeat)),
    }
    out: dict[str, float] = {f"{k}_rt_factor": round(v, 1) for k, v in rt.items()}
    for loop in ("truth", "gy86"):
        out[f"{loop}_over_replay"] = round(rt[loop] / rt["replay"], 3)
        out[f"{loop}_over_bare"] = round(rt[loop] / rt["bare"], 3)
    out["seconds"] = args.seconds
    print(json.dumps(out))


if __name__ == "__main__":
    main()
