"""Run-log snapshots for performance work: save them, change the code, compare.

    PYTHONPATH=. python benchmarks/snapshot_runs.py save DIR
    PYTHONPATH=. python benchmarks/snapshot_runs.py compare DIR

Eleven 4 s runs cover the loop's paths: the three controllers, the three sensor modes,
the float32 estimator, backlash, the sagging battery, dead-zone with delay and PWM steps,
and the two impulse scenarios. ``save`` writes each run's log table as ``NAME.npy``;
``compare`` re-runs them and reports, per run, "same" (byte for byte) or the columns that
differ with their largest absolute difference. Exit status 1 when any differs. A speed-up
that claims to change nothing must leave every run "same" (on the same machine and
library builds: floating-point results may differ between CPUs).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from twin.loop import simulate
from twin.params import Params
from twin.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def configurations() -> dict[str, dict]:
    """The runs, by name: keyword arguments of :func:`twin.loop.simulate`."""
    p = Params()
    push = load_scenario(ROOT / "examples/scenarios/paper_fig7_diagonal_push.toml")
    kick = load_scenario(ROOT / "examples/scenarios/roll_torque_kick.toml")
    return {
        "truth": dict(params=p, sensors="truth"),
        "gy86": dict(params=p, sensors="gy86", seed=3),
        "ideal": dict(params=p, sensors="ideal"),
        "float32": dict(params=p.replace({"estimator.float32": True}), seed=1),
        "backlash": dict(params=p.replace({"actuation.backlash_rw_deg": 2.0,
                                           "actuation.backlash_wheel_deg": 1.0})),
        "battery": dict(params=p.replace({"actuation.battery_model": "lipo3s"})),
        "nonideal": dict(params=p.replace({"actuation.deadzone_duty": 0.05,
                                           "actuation.delay_samples": 1,
                                           "actuation.pwm_bits": 8})),
        "push": dict(params=p, scenario=push),
        "kick_truth": dict(params=p, sensors="truth", scenario=kick),
        "pid": dict(params=p, controller="pid"),
        "survey_lqr": dict(params=p, controller="survey-lqr"),
    }


def differences(reference: np.ndarray, rows: np.ndarray) -> dict[str, str]:
    """Columns that differ, with their largest absolute difference (or why not comparable)."""
    if len(reference) != len(rows):
        return {"rows": f"{len(reference)} -> {len(rows)}"}
    out = {}
    for name in reference.dtype.names or ():
        a, b = reference[name], rows[name]
        if not np.array_equal(a, b, equal_nan=True):
            out[name] = f"{np.nanmax(np.abs(a.astype(float) - b.astype(float))):.2e}"
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("save", "compare"))
    ap.add_argument("dir", type=Path)
    args = ap.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    changed = 0
    for name, kwargs in configurations().items():
        rows = simulate(seconds=4.0, **kwargs).rows
        path = args.dir / f"{name}.npy"
        if args.action == "save":
            np.save(path, rows)
            print(f"{name}: saved {len(rows)} rows")
            continue
        if not path.exists():
            print(f"{name}: no snapshot in {args.dir}", file=sys.stderr)
            return 2
        reference = np.load(path)
        if reference.tobytes() == rows.tobytes():
            print(f"{name}: same")
        else:
            changed += 1
            print(f"{name}: DIFFERS {differences(reference, rows)}")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
