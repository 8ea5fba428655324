"""Firmware in the loop: lockstep speed with the reference C firmware, against
``twin simulate`` with the same controller, in one run.

    PYTHONPATH=. python benchmarks/bench_hil.py [--seconds 10] [--repeat 3] [--json]

Builds ``examples/firmware/unicycle_fw.c`` with the compile command of docs/hil.md, then
alternates, ``--repeat`` times each, a lockstep run over a pseudo-terminal
(:func:`telemetry.hil.runner.run_hil`) and :func:`twin.loop.simulate` with the Python DLQR
on the paper's scenario, both with the estimator in float32 and the same seed. Real-time
factor = simulated run seconds per wall second, best of the repeats; both walls include
the start-up (level calibration and hold: 300 frames the firmware answers too) and,
for the firmware, starting its process. ``hil_over_simulate`` is the ratio of the two
factors (the cost of the serial round trips and the firmware's process).

It also prints how closely the firmware agrees with the Python controller in that run
(the figures docs/hil.md quotes): the largest difference between the firmware's estimate
and the twin's float32 estimator on the same readings, for angles and rates and for wheel
speeds, and in how many frames the firmware's PWM differs from the Python duty rounded to
the same grid (and by how many counts at most).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shlex
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from telemetry.hil.link import ExecLink
from telemetry.hil.runner import HilResult, run_hil
from twin.loop import paper_scenario, simulate
from twin.params import Params
from twin.runlog import STATE_NAMES

ROOT = Path(__file__).resolve().parent.parent


def agreement(result: HilResult) -> dict[str, float]:
    """How closely the firmware agrees with the twin's float32 estimator and DLQR."""
    fw = result.firmware
    pwm_max = fw.run_commands[0].pwm_max
    pwm = np.array([c.pwm for c in fw.run_commands], dtype=float)
    off = np.abs(pwm - np.rint(np.array(fw.shadow_duties) * pwm_max))
    est_fw = np.array([c.est for c in fw.run_commands])
    est_py = np.column_stack([result.rows[f"est_{s}"] for s in STATE_NAMES])
    diff = np.abs(est_fw - est_py).max(axis=0)
    speeds = [STATE_NAMES.index(n) for n in ("rw_speed", "wheel_speed")]
    others = [i for i in range(6) if i not in speeds]
    return {"est_angles_rates_max_abs": float(diff[others].max()),
            "est_speeds_max_abs": float(diff[speeds].max()),
            "pwm_frames_off": int((off.max(axis=1) > 0).sum()), "pwm_frames": len(off),
            "pwm_max_counts_off": float(off.max())}


def build_firmware(folder: Path) -> Path:
    """The reference firmware, built with the documented command into ``folder``."""
    text = (ROOT / "docs" / "hil.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- compile-begin -->\n```\w*\n(.*?)\n```", text, re.S)
    if m is None:
        raise SystemExit("docs/hil.md: compile command missing")
    argv = [str(ROOT / a) if a.startswith("examples/") else a for a in shlex.split(m.group(1))]
    subprocess.run(argv, cwd=folder, check=True)
    return folder / argv[argv.index("-o") + 1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = Params()
    p = dataclasses.replace(base, estimator=dataclasses.replace(base.estimator, float32=True))
    scenario = paper_scenario()
    hil_rt, sim_rt, frames = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        exe = build_firmware(folder)
        simulate(p, seconds=0.1, scenario=scenario)  # warm the pool and caches
        for _ in range(args.repeat):
            link = ExecLink(f"{exe} {{port}}", folder / "firmware.log")
            t0 = time.perf_counter()
            r = run_hil(link, folder / "hil.tlmj", p, seconds=args.seconds, seed=0,
                        scenario=scenario)
            wall = time.perf_counter() - t0
            if r.fault is not None or r.fell:
                raise SystemExit(f"bench_hil: the firmware run failed: {r.fault or 'fell'}")
            hil_rt.append(r.seconds / wall)
            agree = agreement(r)
            frames = r.stats.frames
            q = simulate(p, seconds=args.seconds, seed=0, scenario=scenario)
            sim_rt.append(q.rt_factor)
            latency = r.stats.latency_ms()
    out = {"seconds": args.seconds, "repeat": args.repeat, "frames": frames,
           "hil_rt_factor": max(hil_rt), "simulate_rt_factor": max(sim_rt),
           "hil_over_simulate": max(hil_rt) / max(sim_rt),
           "hil_latency_ms_p50": latency["p50"], "hil_latency_ms_p99": latency["p99"],
           **agree}
    if args.json:
        print(json.dumps(out))
        return
    print(f"lockstep with the C firmware: {out['hil_rt_factor']:.1f}x real time "
          f"({frames} frames, round trip p50 {out['hil_latency_ms_p50']:.3f} ms, "
          f"p99 {out['hil_latency_ms_p99']:.3f} ms)")
    print(f"twin simulate, Python DLQR:   {out['simulate_rt_factor']:.1f}x real time")
    print(f"ratio: {out['hil_over_simulate']:.2f}")
    print(f"agreement: estimates within {out['est_angles_rates_max_abs']:.1e} rad (rad/s) "
          f"for angles and rates, {out['est_speeds_max_abs']:.1e} rad/s for wheel speeds; "
          f"PWM off in {out['pwm_frames_off']} of {out['pwm_frames']} frames, by at most "
          f"{out['pwm_max_counts_off']:.0f} count(s)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
