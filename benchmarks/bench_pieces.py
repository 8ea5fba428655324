"""The pieces behind the closed loop's cost, each timed alone (docs/sensors-and-control.md).

    PYTHONPATH=. python benchmarks/bench_pieces.py [--calls 20000]

Prints one JSON object:

``build_ms``
    Building a world: ``pybullet.connect`` (DIRECT), the ground plane (the first
    ``createMultiBody`` of a ``GEOM_PLANE``), a whole ``Simulation``, and a GY-86
    ``ClosedLoop`` as the first run in a process (no pooled simulation, no LQR design,
    no Kalman gain schedule) and as a later one. Best of 5.
``new_process``
    In a fresh interpreter: the main thread's CPU time [ms] and minor page faults of
    building its first ``Simulation``, and the CPU time of closing it (best of 3
    interpreters). A world built in memory an earlier one freed faults few pages; how
    much freed memory the allocator keeps depends on what the process did before.
``lqr_design_ms``
    SciPy's two calls of the LQR design (``expm`` of ``twin.controllers.zoh``,
    ``solve_discrete_are`` of ``twin.controllers.dlqr``) inside
    ``twin.controllers.serial_blas`` as the design makes them, and without it
    (``unlimited_*``): the main thread's CPU time and the other threads' from the start
    to 0.3 s after the calls (OpenBLAS's workers busy-waiting). Best of 5.
``call_us``
    One call, in a tight loop (hot caches), of the PyBullet queries the loop makes
    (``getJointStates`` of both joints, ``getLinkState`` of the body with its
    velocity), of the twin's tilt filter (``twin.kalman``: full ``predict`` + ``update``,
    and ``step_with_gain``, what the estimator does once a step's gain is known), of
    filterpy on the same filter for reference (full steps, and its functional
    ``predict_steadystate`` + ``update_steadystate``), and of the twin's
    ``SensorSuite.read`` and
    ``Estimator.update`` (gain known). Best of 3 batches of ``--calls``.
``import_s``
    ``import`` of python-control, ``scipy.signal`` and ``filterpy.kalman`` in a fresh
    interpreter each (best of 3).
``max_electrical_torque_nm``
    The largest reaction-wheel electrical torque before the motor's limit
    (``motor_rw.max_torque``) in the shipped scenarios, GY-86 sensors, 5 s: whether the
    limit binds there.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pybullet
import scipy.linalg
from filterpy.kalman import KalmanFilter, predict_steadystate, update_steadystate
from pybullet_utils import bullet_client

from twin.controllers import DESIGNS, bryson_weights, serial_blas
from twin.estimator import Estimator, TiltFilters, axis_noise, inverse_diagonal
from twin.kalman_schedule import SCHEDULES
from twin.loop import ClosedLoop
from twin.model import derived_model
from twin.params import Params
from twin.quiet import c_output_silenced
from twin.scenario import load_scenario
from twin.sensing import SensorSuite, spawn_generators
from twin.simulation import Simulation, SimulationPool

ROOT = Path(__file__).resolve().parent.parent


def best_ms(make: Callable[[], object], repeat: int = 5) -> float:
    """Best wall time [ms] of ``make()``, closing what it returns if it can close."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        made = make()
        best = min(best, time.perf_counter() - start)
        close = getattr(made, "close", None)
        if close is not None:
            close()
    return 1e3 * best


def build_ms(params: Params) -> dict[str, float]:
    def connect() -> bullet_client.BulletClient:
        with c_output_silenced():
            return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)

    def plane_ms() -> float:
        client = connect()
        shape = client.createCollisionShape(pybullet.GEOM_PLANE)
        start = time.perf_counter()
        client.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape)
        wall = time.perf_counter() - start
        client.disconnect()
        return 1e3 * wall

    class Disconnecting:
        def __init__(self) -> None:
            self.client = connect()

        def close(self) -> None:
            self.client.disconnect()

    def first_loop() -> ClosedLoop:
        SCHEDULES.clear()
        DESIGNS.clear()
        return ClosedLoop(params)

    first = best_ms(first_loop)
    pool = SimulationPool()
    ClosedLoop(params, pool=pool).close()  # leaves a pooled world, a design and a schedule
    return {
        "connect": best_ms(Disconnecting),
        "ground_plane": min(plane_ms() for _ in range(5)),
        "simulation": best_ms(lambda: Simulation(params)),
        "loop_first_run": first,
        "loop_later_run": best_ms(lambda: ClosedLoop(params, pool=pool)),
    }


NEW_PROCESS = """
import json, resource, time
from twin.params import Params
from twin.simulation import Simulation
faults, cpu = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt, time.thread_time()
sim = Simulation(Params())
build = time.thread_time() - cpu
faults = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - faults
cpu = time.thread_time()
sim.close()
print(json.dumps({"build_ms": 1e3 * build, "build_page_faults": faults,
                  "close_ms": 1e3 * (time.thread_time() - cpu)}))
"""


def new_process() -> dict[str, float]:
    runs = [json.loads(subprocess.run([sys.executable, "-c", NEW_PROCESS], cwd=ROOT,
                                      capture_output=True, text=True,
                                      check=True).stdout.split("\n")[-2])
            for _ in range(3)]
    return {key: min(run[key] for run in runs) for key in runs[0]}


def lqr_design_ms(params: Params) -> dict[str, float]:
    def cpu_ms(calls: Callable[[], object]) -> tuple[float, float]:
        best_main, best_others = math.inf, math.inf
        for _ in range(5):
            time.sleep(0.3)  # the workers of an earlier call asleep again
            process, main = time.process_time(), time.thread_time()
            calls()
            main = time.thread_time() - main
            time.sleep(0.3)
            best_main = min(best_main, main)
            best_others = min(best_others, time.process_time() - process - main)
        return 1e3 * best_main, 1e3 * max(0.0, best_others)

    model = derived_model(params)
    n, m = model.B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = model.A, model.B
    q, r = bryson_weights(params.lqr)
    ts = params.timing.control_dt

    def unlimited() -> None:
        e = scipy.linalg.expm(aug * ts)
        scipy.linalg.solve_discrete_are(e[:n, :n], e[:n, n:], q, r)

    def limited() -> None:
        with serial_blas():
            e = scipy.linalg.expm(aug * ts)
        with serial_blas():
            scipy.linalg.solve_discrete_are(e[:n, :n], e[:n, n:], q, r)

    main, others = cpu_ms(limited)
    unlimited_main, unlimited_others = cpu_ms(unlimited)
    return {"main_thread": main, "other_threads": others,
            "unlimited_main_thread": unlimited_main,
            "unlimited_other_threads": unlimited_others}


def call_us(params: Params, calls: int) -> dict[str, float]:
    def per_call(f: Callable[[], object]) -> float:
        return 1e6 * min(timeit.repeat(f, number=calls, repeat=3)) / calls

    loop = ClosedLoop(params)
    for _ in range(100):
        loop.step()
    sim = loop.sim
    out = {"getJointStates": per_call(sim._get_joint_states),
           "getLinkState": per_call(sim._get_body_state)}
    body = sim.body_motion()
    loop.close()

    tilt = TiltFilters(axis_noise(params), params.timing.control_dt)
    tilt.step(0.0, 0.0, 0.0, 0.0)
    kf, u, z = tilt._kf, np.zeros((2, 1)), np.zeros((2, 1))
    out["kalman_predict_update"] = per_call(lambda: (kf.predict(u), kf.update(z)))
    known_gain = (kf.K.copy(), kf.P.copy())
    out["kalman_step_with_gain"] = per_call(lambda: kf.step_with_gain(u, z, *known_gain))
    # the same two steps in filterpy, the reference twin.kalman reproduces bit for bit
    ref = KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
    ref.F, ref.B, ref.H, ref.Q, ref.R = kf.F, kf.B, kf.H, kf.Q, kf.R
    ref.inv = inverse_diagonal
    out["filterpy_predict_update"] = per_call(lambda: (ref.predict(u=u), ref.update(z, H=ref.H)))
    out["filterpy_steadystate_pair"] = per_call(
        lambda: update_steadystate(predict_steadystate(ref.x, ref.F, u, ref.B), z,
                                   known_gain[0], ref.H))

    sensors = SensorSuite(params, spawn_generators(0)["imu"])
    accel = (0.1, -0.2, 0.05)
    reading = sensors.read(body.rotation, body.omega, accel, 0.1, 0.2)
    out["sensor_read"] = per_call(
        lambda: sensors.read(body.rotation, body.omega, accel, 0.1, 0.2))
    estimator = Estimator(params)
    # run the schedule to its fixed point first, so every timed update knows its gain
    estimator.tilt.seed((0.0, 0.0, 0.0, 0.0), (0.0, 0.0), updates=10_000)
    out["estimator_update"] = per_call(lambda: estimator.update(reading.imu, 0, 0))
    return out


def import_s(module: str) -> float:
    code = f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
    return min(float(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                    text=True, check=True).stdout.split()[-1])
               for _ in range(3))


def max_electrical_torque(params: Params) -> dict[str, float]:
    motor = params.motor_rw
    gain = motor.torque_constant / motor.resistance
    out = {}
    for path in sorted((ROOT / "examples" / "scenarios").glob("*.toml")):
        name, scenario = path.stem, load_scenario(path)
        loop = ClosedLoop(params, scenario=scenario)
        actuator, peak = loop.actuator, [0.0]

        def watched(sim: Simulation, duty_rw: float, duty_wheel: float, volts: float,
                    joints: object = None, actuator=actuator, apply=actuator.apply,
                    peak=peak) -> tuple[float, float]:
            torques = apply(sim, duty_rw, duty_wheel, volts, joints)
            duty = min(1.0, max(-1.0, actuator.filters[0].y))
            speed = actuator.speeds[0]
            peak[0] = max(peak[0], abs(gain * (volts * duty - motor.emf_constant * speed)))
            return torques

        actuator.apply = watched  # type: ignore[method-assign]
        for _ in range(round(5.0 / params.timing.control_dt)):
            loop.step()
            if loop.fell:
                break
        loop.close()
        out[name] = round(peak[0], 2)
    out["limit"] = motor.max_torque
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args()
    params = Params()
    result = {
        "build_ms": {k: round(v, 2) for k, v in build_ms(params).items()},
        "new_process": {k: round(v, 2) for k, v in new_process().items()},
        "lqr_design_ms": {k: round(v, 2) for k, v in lqr_design_ms(params).items()},
        "call_us": {k: round(v, 2) for k, v in call_us(params, args.calls).items()},
        "import_s": {m: round(import_s(m), 2)
                     for m in ("control", "scipy.signal", "filterpy.kalman")},
        "max_electrical_torque_nm": max_electrical_torque(params),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
