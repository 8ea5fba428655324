"""Accuracy of the offline reference smoother against the truth, on twin runs.

    PYTHONPATH=. python benchmarks/smoother_accuracy.py [--seeds 5] [--seconds 6]
        [--disturbance-walk W] [--accel-variance-scale S] [--json]

Per case and seed the twin's sensed closed loop (GY-86 sensors, level calibration,
Kalman estimator, LQR) makes a log whose true state is known; the smoother
(:func:`telemetry.replay.reference.smooth_reference`) rebuilds the state from the log's
raw readings and duties with the *nominal* parameters and the run's level calibration
(what the firmware's header carries; ``--uncalibrated``: without it). Printed: the RMS
error against the truth of the onboard estimate and of the smoothed state, per state
(angles in deg, rates and wheel speeds in deg/s), the mean and the worst over the
seeds. Cases:

* ``release``: nominal robot released at rest from roll −4°, pitch 3° (the example
  log's scenario, ``telemetry.replay.example``);
* ``push``: nominal robot, upright start, the two diagonal 4 N pushes of
  ``examples/scenarios/paper_fig7_diagonal_push.toml``;
* ``changed``: the example's changed robot (``telemetry.replay.example.PERTURBATION``:
  +15 % reaction-wheel inertia, 0.5° backlash, 2 °/s gyro-bias spread) released as in
  ``release``, smoothed with the nominal model (model error).

With ``--plant`` also the plant replay's 50 ms prediction error *against the truth* in
the ``release`` case when the twin restarts from the onboard estimate (``est``), the
older rebuild (``measured``: encoder central differences and the estimate) or the
smoothed state: RMS over the windows at the window start and 50 ms later, roll and
pitch in deg.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from telemetry.replay import plant
from telemetry.replay.axismodel import SmootherSettings
from telemetry.replay.calibration import twin_calibration
from telemetry.replay.example import PERTURBATION
from telemetry.replay.reference import replay_reference, smooth_reference
from twin import runlog
from twin.loop import simulate
from twin.params import Params
from twin.scenario import Initial, Scenario, load_scenario

PUSH = Path(__file__).resolve().parents[1] / "examples/scenarios/paper_fig7_diagonal_push.toml"
STATES = ("roll", "pitch", "roll_rate", "pitch_rate", "rw_speed", "wheel_speed")


def cases() -> dict[str, tuple[Params, Scenario]]:
    release = Scenario(initial=Initial(roll=math.radians(-4.0), pitch=math.radians(3.0)))
    return {"release": (Params(), release),
            "push": (Params(), load_scenario(PUSH)),
            "changed": (Params().replace(PERTURBATION), release)}


def rms_deg(err: np.ndarray) -> float:
    return math.degrees(float(np.sqrt(np.mean(err[np.isfinite(err)] ** 2))))


def run(seeds: int, seconds: float, settings: SmootherSettings,
        calibrated: bool = True) -> dict:
    nominal = Params()
    out: dict = {"settings": vars(settings), "seeds": seeds, "seconds": seconds, "cases": {}}
    smooth_s = log_s = 0.0
    for name, (params, scenario) in cases().items():
        table = {s: {"est": [], "smoothed": []} for s in STATES}
        for seed in range(1, seeds + 1):
            print(f"  {name} seed {seed}", file=sys.stderr)
            rows = simulate(params, seconds=seconds, seed=seed, scenario=scenario).rows
            calibration = twin_calibration(params, seed) if calibrated else None
            t0 = time.perf_counter()
            ref = smooth_reference(rows, nominal, calibration, settings)
            smooth_s += time.perf_counter() - t0
            log_s += len(rows) * nominal.timing.control_dt
            true, est = runlog.states(rows, "true"), runlog.states(rows, "est")
            for s in STATES:
                j = runlog.STATE_NAMES.index(s)
                table[s]["est"].append(rms_deg(est[:, j] - true[:, j]))
                table[s]["smoothed"].append(rms_deg(ref.states[:, j] - true[:, j]))
        out["cases"][name] = {
            s: {k: {"mean": float(np.mean(v)), "max": float(np.max(v))} for k, v in d.items()}
            for s, d in table.items()}
    out["smoother_x_realtime"] = log_s / smooth_s
    return out


def plant_vs_truth(seeds: int, seconds: float, settings: SmootherSettings) -> dict:
    """50 ms plant prediction error against the truth per reference (module docstring)."""
    params, scenario = cases()["release"]
    steps = plant.horizon_steps((50,), params.timing.control_dt_us)[0]
    errs: dict[str, dict[str, list[float]]] = {}
    for seed in range(1, seeds + 1):
        print(f"  plant seed {seed}", file=sys.stderr)
        rows = simulate(params, seconds=seconds, seed=seed, scenario=scenario).rows
        calibration = twin_calibration(params, seed)
        true = runlog.states(rows, "true")
        for choice in ("est", "measured", "smoothed"):
            ref = replay_reference(rows, params, choice, calibration, settings)
            pred = plant.predict(rows, params, reference=(ref.states, ref.kind))
            for at, k in (("start", 0), ("h50ms", steps)):
                e = pred.predicted[:, k] - true[pred.starts + k]
                for s in ("roll", "pitch"):
                    j = runlog.STATE_NAMES.index(s)
                    errs.setdefault(choice, {}).setdefault(f"{s}.{at}", []).append(
                        rms_deg(e[:, j]))
    return {c: {k: float(np.mean(v)) for k, v in d.items()} for c, d in errs.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=6.0)
    default = SmootherSettings()
    ap.add_argument("--disturbance-walk", type=float, default=default.disturbance_walk)
    ap.add_argument("--accel-variance-scale", type=float,
                    default=default.accel_variance_scale)
    ap.add_argument("--uncalibrated", action="store_true",
                    help="smooth the raw readings without the run's level calibration")
    ap.add_argument("--plant", action="store_true",
                    help="also the plant replay's prediction error against the truth")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    settings = SmootherSettings(args.disturbance_walk, args.accel_variance_scale)
    res = run(args.seeds, args.seconds, settings, calibrated=not args.uncalibrated)
    if args.plant:
        res["plant_vs_truth"] = plant_vs_truth(args.seeds, args.seconds, settings)
    if args.json:
        print(json.dumps(res))
        return
    print(f"RMS error against the truth, seeds 1-{args.seeds}, {args.seconds:g} s "
          "(deg, deg/s): onboard estimate -> smoothed, mean (worst)")
    for name, table in res["cases"].items():
        print(f"{name}:")
        for s, d in table.items():
            e, m = d["est"], d["smoothed"]
            print(f"  {s:12s} {e['mean']:7.3f} ({e['max']:.3f}) -> "
                  f"{m['mean']:6.3f} ({m['max']:.3f})")
    print(f"smoother: {res['smoother_x_realtime']:.0f} x real time")
    if args.plant:
        print("plant replay, release case, RMS error against the truth (deg), mean over "
              "seeds: window start / 50 ms")
        for choice, d in res["plant_vs_truth"].items():
            print(f"  restart from {choice:9s} roll {d['roll.start']:.3f} / "
                  f"{d['roll.h50ms']:.3f}   pitch {d['pitch.start']:.3f} / "
                  f"{d['pitch.h50ms']:.3f}")


if __name__ == "__main__":
    main()
