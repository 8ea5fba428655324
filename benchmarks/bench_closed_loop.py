"""Closed-loop speed against bare PyBullet stepping of the same URDF, measured in one run.

    PYTHONPATH=. python benchmarks/bench_closed_loop.py [--seconds 10] [--repeat 3] [--cpu-clock]

Prints one JSON object. Real-time factors (simulated s per wall s, best of ``--repeat``)
of whole runs as a user makes them (``twin.loop.simulate``: construction, level
calibration and warm-up included):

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
    and the Kalman estimator, as the first run in a process (a study's worker's first):
    the ``twin.simulation.SimulationPool`` the benchmark passes emptied (closing its
    worlds, not timed), so the run builds its world (a new PyBullet client), which the
    pool keeps; the LQR designed, the Kalman filter computing its covariance recursion.
``truth_warm``, ``gy86_warm``
    The same as a later run in the process: the world the first run left in the pool,
    the LQR design and the Kalman gain schedule (``twin.kalman_schedule``) of that run
    reused.

and their ratios to ``replay`` and ``bare``. Then the cost of each layer per control
step (µs, stepping only, construction excluded, best of ``--repeat``), each layer timed
on the same run's work so that differences are the layer's own:

``physics``   the torque replay (stepSimulation and the torque call);
``motor``     the actuator (``twin.motor.Actuator``) at the physics rate driving the
              physics from the run's duties (joint query, duty filter, motor law;
              reproduced exactly);
``truth``     the whole true-state loop (adds the state read, LQR, actuator chain, log row);
``gy86_warm`` the whole sensor loop (adds the IMU and encoder models and the estimator).

``layer_*_pct_of_physics`` are the increments as a percentage of ``physics``. Apart from
the chain, ``layer_queries`` is the torque replay plus only the PyBullet queries the
GY-86 loop makes (12 per control step, nothing computed): the floor of any loop that
keeps the exact motor law and the accelerometer model. Quote ratios: the machines are
shared and noisy. ``--cpu-clock`` times by the main thread's CPU time instead of the wall
clock: on a machine busy with other work the wall clock also counts their turns on the
cores; PyBullet and the twin run on that one thread, so its CPU time is the work done (the
process's CPU time would also count other threads: an older tree's LQR design left
OpenBLAS's workers busy-waiting on another core, see ``twin.controllers.serial_blas``).

Before/after figures of a change: ``benchmarks/compare_trees.py``, which runs each tree's
own copy of this script, so both must time the same work. A first run here counts what
it counted when the process had one pool of its own, emptied before a first run, where
the run left its world: building the world, not closing it (a run without a pool closes
its world at its end: ``new_process`` of ``bench_pieces.py``). Timed without the pool,
a first run also counted the closing, and its world was built beside the pool's open one
in new memory, its pages faulted in (``new_process``'s ``build_page_faults``), where an
older tree's first run built it in the memory the emptied pool's world had just freed.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time
from collections.abc import Callable

import numpy as np
import pybullet

from twin.controllers import DESIGNS
from twin.kalman_schedule import SCHEDULES
from twin.loop import ClosedLoop, paper_scenario, simulate
from twin.motor import Actuator
from twin.params import Params
from twin.simulation import Simulation, SimulationPool
from twin.urdf import REACTION_WHEEL_JOINT, WHEEL_JOINT

clock = time.perf_counter
"""The timer: the wall clock, or the main thread's CPU time with ``--cpu-clock``."""


class RecordedRun:
    """A true-state run's per-physics-step joint torques, its duties and final state."""

    def __init__(self, params: Params, seconds: float) -> None:
        # a simulation of its own (not the pool's): its stepping is wrapped to record
        with Simulation(params) as sim:
            loop = ClosedLoop(params, sensors="truth", scenario=paper_scenario(), sim=sim)
            self.torques: list[tuple[float, float]] = []
            self.duties: list[tuple[float, float]] = []
            apply = sim.apply_joint_torques

            def record(tau_rw: float, tau_wheel: float) -> None:
                self.torques.append((tau_rw, tau_wheel))
                apply(tau_rw, tau_wheel)

            sim.apply_joint_torques = record  # type: ignore[method-assign]
            for _ in range(self.control_steps(params, seconds)):
                loop.step()
                self.duties.append(tuple(loop.act.applied.tolist()))  # type: ignore[arg-type]
            self.final = sim.true_state()

    @staticmethod
    def control_steps(params: Params, seconds: float) -> int:
        return round(seconds / params.timing.control_dt)

    def check(self, sim: Simulation) -> None:
        if not np.array_equal(sim.true_state(), self.final):
            raise RuntimeError("the replay did not reproduce the run: not the same work")


def raw_stepping(sim: Simulation) -> tuple[Callable[..., None], Callable[[], None]]:
    """PyBullet's torque call and step bound to ``sim``'s client, nothing of the twin's
    around them: ``set_torques(forces=(tau_rw, -tau_wheel))`` (the wheel joint's sign is
    flipped in the URDF, see twin.urdf, as Simulation does) and ``step()``."""
    cid = sim.client._client
    joints = [sim.joints[REACTION_WHEEL_JOINT], sim.joints[WHEEL_JOINT]]
    set_torques = functools.partial(pybullet.setJointMotorControlArray, sim.robot, joints,
                                    pybullet.TORQUE_CONTROL, physicsClientId=cid)
    return set_torques, functools.partial(pybullet.stepSimulation, physicsClientId=cid)


def replay_wall(params: Params, run: RecordedRun) -> float:
    """Wall seconds of stepping while replaying the run's torques open loop."""
    with Simulation(params) as sim:
        sim.reset(paper_scenario().initial_state())
        set_torques, step = raw_stepping(sim)
        start = clock()
        for tau_rw, tau_wheel in run.torques:
            set_torques(forces=(tau_rw, -tau_wheel))
            step()
        wall = clock() - start
        run.check(sim)
    return wall


def queries_wall(params: Params, run: RecordedRun) -> float:
    """Wall seconds of the torque replay plus the PyBullet queries the GY-86 loop makes,
    at the same points and with nothing computed: per control period one body read and
    one joint read, a joint read before each later physics step (the motor law's speeds)
    and the body read one step before the next sample (the accelerometer)."""
    n = params.timing.substeps
    with Simulation(params) as sim:
        sim.reset(paper_scenario().initial_state())
        set_torques, step = raw_stepping(sim)
        read_body, read_joints = sim._get_body_state, sim._get_joint_states
        torques = iter(run.torques)
        start = clock()
        for _ in run.duties:
            read_body()
            read_joints()
            for i in range(n):
                if i:
                    read_joints()
                tau_rw, tau_wheel = next(torques)
                set_torques(forces=(tau_rw, -tau_wheel))
                step()
                if i == n - 2:
                    read_body()
        wall = clock() - start
        run.check(sim)
    return wall


def motor_wall(params: Params, run: RecordedRun) -> float:
    """Wall seconds of the actuator driving the physics from the run's duties."""
    n = params.timing.substeps
    volts = params.motor_rw.supply_voltage
    with Simulation(params) as sim:
        sim.reset(paper_scenario().initial_state())
        actuator = Actuator(params)
        start = clock()
        for duty_rw, duty_wheel in run.duties:
            for _ in range(n):
                actuator.apply(sim, duty_rw, duty_wheel, volts)
                sim.step()
        wall = clock() - start
        run.check(sim)
    return wall


def loop_wall(params: Params, seconds: float, sensors: str) -> float:
    """Wall seconds of stepping a constructed loop (construction excluded)."""
    loop = ClosedLoop(params, sensors=sensors)
    start = clock()
    for _ in range(RecordedRun.control_steps(params, seconds)):
        loop.step()
    wall = clock() - start
    loop.close()
    return wall


def bare_rt_factor(params: Params, seconds: float) -> float:
    """Real-time factor of stepSimulation alone, robot released upright."""
    with Simulation(params) as sim:
        sim.reset()
        step = functools.partial(pybullet.stepSimulation, physicsClientId=sim.client._client)
        n = round(seconds / params.timing.physics_dt)
        start = clock()
        for _ in range(n):
            step()
        return seconds / (clock() - start)


def simulate_rt_factor(params: Params, seconds: float, sensors: str,
                       pool: SimulationPool, first: bool) -> float:
    """Real-time factor of ``twin.loop.simulate`` (construction included) with its world
    from ``pool``: as the first run in a process (``first``: the pool emptied, no Kalman
    gain schedule, no LQR design yet) or as a later one (what an earlier run left)."""
    if first:
        pool.close()
        SCHEDULES.clear()
        DESIGNS.clear()
    start = clock()
    result = simulate(params, seconds=seconds, sensors=sensors, pool=pool)
    return result.seconds / (clock() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cpu-clock", action="store_true",
                        help="time by the main thread's CPU time (see the module docstring)")
    args = parser.parse_args()
    if args.cpu_clock:
        global clock
        clock = time.thread_time
    params, seconds = Params(), args.seconds
    run = RecordedRun(params, seconds)
    pool = SimulationPool()

    def simulate_wall(sensors: str, first: bool) -> Callable[[], float]:
        return lambda: seconds / simulate_rt_factor(params, seconds, sensors, pool, first)

    # Every measurement once per round, rounds repeated: a slow spell of the shared
    # machine then hits all of them, and the best of the rounds is kept for each.
    measures: dict[str, Callable[[], float]] = {
        "bare": lambda: seconds / bare_rt_factor(params, seconds),
        "replay": lambda: replay_wall(params, run),
        "truth": simulate_wall("truth", first=True),
        "truth_warm": simulate_wall("truth", first=False),
        "gy86": simulate_wall("gy86", first=True),
        "gy86_warm": simulate_wall("gy86", first=False),
        "layer_queries": lambda: queries_wall(params, run),
        "layer_motor": lambda: motor_wall(params, run),
        "layer_truth": lambda: loop_wall(params, seconds, "truth"),
        "layer_gy86_warm": lambda: loop_wall(params, seconds, "gy86"),
    }
    wall = {name: math.inf for name in measures}
    for _ in range(args.repeat):
        for name, measure in measures.items():
            wall[name] = min(wall[name], measure())
    loops = ("truth", "truth_warm", "gy86", "gy86_warm")
    rt = {name: seconds / wall[name] for name in ("bare", "replay", *loops)}
    out: dict[str, float] = {f"{k}_rt_factor": round(v, 1) for k, v in rt.items()}
    for loop in loops:
        out[f"{loop}_over_replay"] = round(rt[loop] / rt["replay"], 3)
        out[f"{loop}_over_bare"] = round(rt[loop] / rt["bare"], 3)
    per_step = 1e6 / RecordedRun.control_steps(params, seconds)
    physics = wall["replay"] * per_step
    out["layer_physics_us_per_control_step"] = round(physics, 1)
    queries = wall["layer_queries"] * per_step
    out["layer_queries_us_per_control_step"] = round(queries, 1)
    out["layer_queries_pct_of_physics"] = round(100.0 * (queries - physics) / physics, 1)
    previous = physics
    for name in ("motor", "truth", "gy86_warm"):
        us = wall[f"layer_{name}"] * per_step
        out[f"layer_{name}_us_per_control_step"] = round(us, 1)
        out[f"layer_{name}_pct_of_physics"] = round(100.0 * (us - previous) / physics, 1)
        previous = us
    out["seconds"] = seconds
    print(json.dumps(out))


if __name__ == "__main__":
    main()
