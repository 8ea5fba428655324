"""Make the shipped synthetic field log: the emulator on a deliberately perturbed robot.

``python -m telemetry.replay.example OUT.journal [--seconds S] [--seed N] [--nominal]``
runs the twin's sensed closed loop (GY-86 sensors, level calibration, Kalman estimator,
LQR) on a robot that differs from Table I by :data:`PERTURBATION`, streams it through
the emulated firmware (:func:`telemetry.emulator.firmware_frames`, 115200 baud; the
header carries the run's level calibration) and writes what a recorder would have
journalled, with host receive times that include a clock drift of
:data:`DRIFT_PPM` and a random USB latency of 1–4 ms. The log is synthetic: no robot
produced it. Replayed against the nominal twin it must fail named thresholds.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from telemetry import emulator
from telemetry.journal import JournalWriter
from twin.params import Params

PERTURBATION: dict[str, float] = {
    "robot.rw_inertia": Params().robot.rw_inertia * 1.15,  # +15 %; J_br follows by half
    "actuation.backlash_rw_deg": 0.5,  # reaction wheel gearbox backlash
    "imu.gyro_bias_sigma": 2.0,  # poorly calibrated gyro [deg/s]
}
"""How the example robot differs from the nominal parameters."""
DRIFT_PPM = 40.0
"""MCU clock runs this much fast against the host [ppm]."""
HOST_T0_NS = 1_700_000_000_000_000_000


def run_twin(params: Params, seconds: float, seed: int
             ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The sensed closed loop from roll -4 deg, pitch 3 deg: ``(rows, calibration)``,
    the calibration being the estimator's ``(level_offset, gyro_offset)``."""
    from twin import runlog
    from twin.loop import ClosedLoop
    from twin.scenario import Initial, Scenario

    sc = Scenario(initial=Initial(roll=np.deg2rad(-4.0), pitch=np.deg2rad(3.0)))
    loop = ClosedLoop(params, seed=seed, scenario=sc)
    try:
        assert loop.estimator is not None
        cal = loop.estimator.calibration()
        rows = []
        for _ in range(round(seconds * 1e6 / params.timing.control_dt_us)):
            rows.append(loop.step())
            if loop.fell:
                break
    finally:
        loop.close()
    return np.array(rows, dtype=runlog.DTYPE), cal


def make_example(path: str | Path, seconds: float = 6.0, seed: int = 7,
                 drift_ppm: float = DRIFT_PPM, perturbed: bool = True) -> int:
    """Write the example journal; returns the number of samples.

    ``perturbed=False`` makes the same log from the nominal robot (how the field-log
    thresholds are set, docs/replay.md). The header carries the run's level calibration.
    """
    p = Params().replace(PERTURBATION) if perturbed else Params()
    rows, cal = run_twin(p, seconds, seed)
    rng = np.random.default_rng([seed, 0x1A7E])
    header = emulator.header_from_twin(p, cal)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    with JournalWriter(path) as jw:
        jw.event("open", host_ns=HOST_T0_NS, port="emulator")
        for ch in emulator.firmware_frames(iter(rows), header):
            host_s = ch.t / (1.0 + drift_ppm * 1e-6) + rng.uniform(1e-3, 4e-3)
            jw.data(ch.data, host_ns=HOST_T0_NS + int(host_s * 1e9))
    return len(rows)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m telemetry.replay.example",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--nominal", action="store_true",
                    help="the nominal robot instead of the perturbed one")
    args = ap.parse_args(argv)
    n = make_example(args.out, args.seconds, args.seed, perturbed=not args.nominal)
    print(f"example: {n} samples -> {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
