"""Gymnasium environment steps per second against ``twin simulate``'s loop, in one run.

    PYTHONPATH=. python benchmarks/bench_env.py [--episodes 3] [--seconds 10] [--cpu-clock]

Both sides make the same runs: the LQR controller on the GY-86 sensors and the Kalman
estimate, the paper's release, ``--seconds`` of simulated time, seeds 0, 1, …:

``simulate``
    ``twin.loop.simulate`` with a ``twin.simulation.SimulationPool`` passed (a built world
    reused from run to run, as a study's worker runs), construction, calibration and
    warm-up included.
``env``
    ``gymnasium.make("UnicycleTwin-v0")``: ``reset(seed=…)`` (the env's own pool reuses
    the world) and one ``step`` per control period with the LQR duties on the
    observation, through Gymnasium's wrappers (time limit, order enforcing, the passive
    checker), the way an agent steps it. The env's run seed is taken from reset's info,
    and its run log is checked to be the bytes ``simulate`` logged (else: not the same
    work, the script raises).

Prints one JSON object: control steps per second of each (total steps over the best of
the interleaved repetitions' wall time) and ``env_over_simulate``, their ratio (the goal
is at least 0.8). ``--cpu-clock`` times by the process's CPU time (on a machine busy with
other work the wall clock also counts their turns on the cores).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium

import twin.envs
from twin.controllers import make_controller
from twin.loop import simulate
from twin.params import Params
from twin.simulation import SimulationPool


def env_episodes(env: gymnasium.Env, seeds: list[int], params: Params
                 ) -> tuple[float, int, list[tuple[int, bytes]]]:
    """Wall seconds and control steps of one episode per seed; each episode's run seed
    and log bytes (for the check)."""
    controller = make_controller("lqr", params)
    steps, logs = 0, []
    start = time.perf_counter()
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            obs, _reward, terminated, truncated, _info = env.step(controller(obs))
            steps += 1
            done = terminated or truncated
        logs.append((info["seed"], env.unwrapped.episode_log().tobytes()))
    return time.perf_counter() - start, steps, logs


def simulate_runs(pool: SimulationPool, run_seeds: list[int], seconds: float
                  ) -> tuple[float, int, list[bytes]]:
    """Wall seconds and control steps of ``twin.loop.simulate`` runs; their log bytes."""
    steps, logs = 0, []
    start = time.perf_counter()
    for seed in run_seeds:
        run = simulate(seconds=seconds, seed=seed, pool=pool)
        steps += len(run.rows)
        logs.append(run.rows.tobytes())
    return time.perf_counter() - start, steps, logs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=twin.envs.EPISODE_SECONDS)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cpu-clock", action="store_true")
    args = parser.parse_args()
    if args.cpu_clock:
        time.perf_counter = time.process_time  # type: ignore[assignment]
    params = Params()
    steps_per_episode = round(args.seconds / params.timing.control_dt)
    env = gymnasium.make(twin.envs.ENV_ID, max_episode_steps=steps_per_episode)
    seeds = list(range(args.episodes))
    best_env = best_sim = float("inf")
    with SimulationPool() as pool:
        for _ in range(args.repeat):  # interleaved: both see the same machine load
            env_wall, env_steps, env_logs = env_episodes(env, seeds, params)
            sim_wall, sim_steps, sim_logs = simulate_runs(
                pool, [s for s, _ in env_logs], args.seconds)
            if [b for _, b in env_logs] != sim_logs:
                raise RuntimeError("the env's runs are not simulate's runs: not the same work")
            best_env, best_sim = min(best_env, env_wall), min(best_sim, sim_wall)
    env.close()
    env_rate, sim_rate = env_steps / best_env, sim_steps / best_sim
    print(json.dumps({
        "episodes": args.episodes, "seconds": args.seconds, "control_steps": env_steps,
        "env_steps_per_s": round(env_rate, 1), "simulate_steps_per_s": round(sim_rate, 1),
        "env_over_simulate": round(env_rate / sim_rate, 3),
        "clock": "cpu" if args.cpu_clock else "wall",
    }))


if __name__ == "__main__":
    main()
