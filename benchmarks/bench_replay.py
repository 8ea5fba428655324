"""Replay speed as multiples of real time: estimator parity and plant k-step prediction.

    PYTHONPATH=. python benchmarks/bench_replay.py [--seconds 10] [--json]

Logged seconds replayed per wall second. The plant figure counts the simulated seconds
(windows x 200 ms, non-overlapping, so about the log's length) and includes the
PyBullet world's construction and the sensor comparison's readings; the estimator figure
is the twin's Kalman filter (with the run's level calibration applied) plus the
controller on every logged row, once with the Kalman gain schedule to compute (as in a
fresh process) and once with it known (``twin.kalman_schedule``). The field-log plant
figure replays the same log with its true state removed, as a field log: the reference
smoother (``telemetry.replay.reference``, timed alone as well) and then the same windows
from the smoothed state. The smoother's CPU time over the plant replay's (process time,
less sensitive to other load than wall time) is the figure to compare across machines.
Plant replay also runs the reaction wheel's momentum balance
(:mod:`telemetry.replay.balance`), timed alone (a second time: the first call also
imports SciPy's optimizer, once per process) and added to the field-log figure. The
twin's log reads a constant battery, so the balance's supply-noise term does not run on
it; the firmware figure replays a shipped firmware log as ``telemetry replay --mode
plant`` does (``examples/logs/firmware-nominal.csv`` with its column map: its noisy
battery reading enters the balance's error), the smoother, the windows and the balance,
after its decoding and rebuild (not timed). Last, the whole ``telemetry.replay.replay`` of
that log (what ``telemetry replay`` does after reading it: preparation, lag, events and
the mode's work) in estimator and in plant mode: the event detection is in these only.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from telemetry.api import open_log
from telemetry.replay import plant
from telemetry.replay.api import prepare
from telemetry.replay.balance import fit_log
from telemetry.replay.calibration import twin_calibration
from telemetry.replay.parity import replay_estimator
from telemetry.replay.reference import replay_reference
from twin import runlog
from twin.kalman_schedule import SCHEDULES
from twin.loop import simulate
from twin.params import Params

FIRMWARE_LOG = Path(__file__).resolve().parent.parent / "examples/logs/firmware-nominal.csv"
FIRMWARE_COLUMNS = FIRMWARE_LOG.with_name("firmware.columns.toml")


def firmware_replay(params: Params) -> tuple[float, float]:
    """Simulated seconds and wall seconds of the field-log plant replay of
    :data:`FIRMWARE_LOG`: its reference smoother, windows and balance."""
    prep = prepare(open_log(FIRMWARE_LOG, FIRMWARE_COLUMNS), params, "plant")
    rows, cal = prep.rows, prep.rebuilt.calibration
    t0 = time.perf_counter()
    ref = replay_reference(rows, prep.params, "auto", cal)
    pred = plant.predict(rows, prep.params, reference=(ref.states, ref.kind))
    fit_log(rows, prep.params, cal, prep.rebuilt.logged)
    assert ref.kind == "smoothed"
    return pred.simulated_s, time.perf_counter() - t0


def firmware_api_replay(params: Params, mode: str) -> float:
    """Logged seconds of :data:`FIRMWARE_LOG` over the wall seconds of its whole
    ``telemetry.replay.replay`` in ``mode`` (reading the file not timed)."""
    from telemetry.replay import replay

    log = open_log(FIRMWARE_LOG, FIRMWARE_COLUMNS)
    t0 = time.perf_counter()
    res = replay(log, mode, params)
    return float(res.log_info["seconds"]) / (time.perf_counter() - t0)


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
    t0, c0 = time.perf_counter(), time.process_time()
    pred = plant.predict(rows, p)
    wall, plant_cpu = time.perf_counter() - t0, time.process_time() - c0
    field = rows.copy()
    for s in runlog.STATE_NAMES:
        field[f"true_{s}"] = np.nan
    t0, c0 = time.perf_counter(), time.process_time()
    ref = replay_reference(field, p, "auto", cal)
    smooth_wall, smooth_cpu = time.perf_counter() - t0, time.process_time() - c0
    pred_field = plant.predict(field, p, reference=(ref.states, ref.kind))
    field_wall = time.perf_counter() - t0
    balance_s = {}
    for run in ("cold", "warm"):  # cold: SciPy's optimizer still to import
        t1, c1 = time.perf_counter(), time.process_time()
        fit_log(field, p, cal)
        balance_s[run] = (time.perf_counter() - t1, time.process_time() - c1)
    balance_wall, balance_cpu = balance_s["warm"]
    fw_seconds, fw_wall = firmware_replay(p)
    assert ref.kind == "smoothed"
    out = {"log_seconds": logged, "estimator_x_realtime": est_rt["warm"],
           "estimator_cold_x_realtime": est_rt["cold"],
           "plant_x_realtime": pred.simulated_s / wall,
           "plant_x_realtime_sim_only": pred.simulated_s / pred.wall_s,
           "plant_windows": len(pred.starts),
           "plant_field_x_realtime": pred_field.simulated_s / field_wall,
           "smoother_x_realtime": logged / smooth_wall,
           "smoother_cpu_over_plant_cpu": smooth_cpu / plant_cpu,
           "plant_field_balance_x_realtime": pred_field.simulated_s / (field_wall
                                                                       + balance_wall),
           "balance_x_realtime": logged / balance_wall,
           "balance_cold_x_realtime": logged / balance_s["cold"][0],
           "balance_cpu_over_plant_cpu": balance_cpu / plant_cpu,
           "plant_firmware_x_realtime": fw_seconds / fw_wall}
    for mode in ("estimator", "plant"):
        out[f"replay_firmware_{mode}_x_realtime"] = firmware_api_replay(p, mode)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"estimator replay: {est_rt['warm']:6.1f} x real time ({logged:.1f} s of log; "
              f"{est_rt['cold']:.1f} x with the Kalman gain schedule still to compute)")
        print(f"plant replay:     {out['plant_x_realtime']:6.1f} x real time "
              f"({len(pred.starts)} windows of 200 ms; "
              f"{out['plant_x_realtime_sim_only']:.1f} x excluding world construction)")
        print(f"plant replay as a field log: {out['plant_field_x_realtime']:6.1f} x real time "
              f"(smoothed reference; the smoother alone {out['smoother_x_realtime']:.0f} x, "
              f"{100 * out['smoother_cpu_over_plant_cpu']:.0f} % of plant replay's CPU time)")
        print(f"  with the reaction wheel's momentum balance: "
              f"{out['plant_field_balance_x_realtime']:6.1f} x real time (the balance alone "
              f"{out['balance_x_realtime']:.0f} x, {100 * out['balance_cpu_over_plant_cpu']:.0f} "
              f"% of plant replay's CPU time; {out['balance_cold_x_realtime']:.0f} x with "
              "SciPy's optimizer still to import)")
        print(f"plant replay of {FIRMWARE_LOG.name} (smoothed reference, windows, balance): "
              f"{out['plant_firmware_x_realtime']:6.1f} x real time")
        print(f"whole replay of {FIRMWARE_LOG.name}: estimator "
              f"{out['replay_firmware_estimator_x_realtime']:.1f} x, plant "
              f"{out['replay_firmware_plant_x_realtime']:.1f} x real time")


if __name__ == "__main__":
    main()
