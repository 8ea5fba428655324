"""Replay speed as multiples of real time: estimator parity and plant k-step prediction.

    PYTHONPATH=. python benchmarks/bench_replay.py [--seconds 10] [--json]

Logged seconds replayed per wall second. The plant figure counts the simulated seconds
(windows x 200 ms, non-overlapping, so about the log's length) and includes the
PyBullet world's construction and the sensor comparison's readings; the estimator figure
is the twin's Kalman filter (with the run's level calibration applied) plus the
controller on every logged row, once with the Kalman gain schedule to compute (as in a
fresh process) and once with it known (``twin.kalman_schedule``).
"""

from __future__ import annotations

import argparse
import json
import time

from telemetry.replay import plant
from telemetry.replay.calibration import twin_calibration
from telemetry.replay.parity import replay_estimator
from twin.kalman_schedule import SCHEDULES
from twin.loop import simulate
from twin.params import Params


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    p = Params()
    rows = simulate(p, seconds=args.seconds, seed=1).rows
    logged = len(rows) * p.timing.control_dt
    cal = twin_calibration(p, seed=1)
    est_rt = {}
    for schedule in ("cold", "warm"):
        if schedule == "cold":
            SCHEDULES.clear()  # as in a fresh process: full Kalman steps
        t0 = time.perf_counter()
        replay_estimator(rows, p, calibration=cal)
        est_rt[schedule] = logged / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    pred = plant.predict(rows, p)
    wall = time.perf_counter() - t0
    out = {"log_seconds": logged, "estimator_x_realtime": est_rt["warm"],
           "estimator_cold_x_realtime": est_rt["cold"],
           "plant_x_realtime": pred.simulated_s / wall,
           "plant_x_realtime_sim_only": pred.simulated_s / pred.wall_s,
           "plant_windows": len(pred.starts)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"estimator replay: {est_rt['warm']:6.1f} x real time ({logged:.1f} s of log; "
              f"{est_rt['cold']:.1f} x with the Kalman gain schedule still to compute)")
        print(f"plant replay:     {out['plant_x_realtime']:6.1f} x real time "
              f"({len(pred.starts)} windows of 200 ms; "
              f"{out['plant_x_realtime_sim_only']:.1f} x excluding world construction)")


if __name__ == "__main__":
    main()
