"""Calibrate the closed-loop field-log thresholds on a population of simulated robots.

``python -m telemetry.replay.calibrate_closedloop [-n N] [--seconds S] [--json]`` is the
closed-loop sibling of :mod:`telemetry.replay.calibrate`, on the same populations: N
nominal firmware-style logs (robots as built) and N changed-robot logs (reaction wheel
10–20 % heavier, wheel friction 30–60 % higher), each on a *calibration* set (runs
``0..N-1``) and a *held-out* set (runs ``N..2N-1``), every one replayed in closed-loop
mode against the nominal twin (:func:`telemetry.replay.replay`, ungated). The
candidates are the statistics' relative differences (:data:`CANDIDATES`); the gates are
chosen as there (:func:`telemetry.replay.calibrate.choose_gates`: the threshold is the
worst nominal calibration value plus a quarter of the nominal range, so every nominal
calibration log passes; at most two gates, most detections first). Candidates whose
threshold would exceed :data:`MAX_REL_DIFF` are left out: a statistic that differs by
more than that between healthy robots and the twin says nothing a gate can use.
``closed_loop.fall_mismatch`` gates on top (a log that fell and a twin that did not).
The held-out set gives the false-alarm and detection rates docs/replay.md quotes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence

import numpy as np

from telemetry.replay.calibrate import (
    MARGIN,
    Gate,
    choose_gates,
    rates,
    rounded_outward,
    separation,
)
from telemetry.replay.metrics import Thresholds

STATISTICS: tuple[str, ...] = (
    *(f"{kind}_{angle}" for kind in ("rms", "peak", "recovery", "spectral_peak")
      for angle in ("roll", "pitch")),
    "envelope_rw_speed", "envelope_wheel_speed")
"""The closed-loop statistics (:mod:`telemetry.replay.closedloop`)."""
CANDIDATES: tuple[str, ...] = tuple(f"closed_loop.{s}.rel_diff" for s in STATISTICS)
"""Metrics a closed-loop field-log threshold may gate."""
MAX_REL_DIFF = 1.0
"""A gate looser than this (the twin's statistic twice the log's, or half) is no gate."""


def replay_metrics(kind: str, run: int, seconds: float) -> dict[str, float]:
    """Closed-loop metric values of one simulated firmware log (ungated)."""
    from telemetry.replay import replay
    from telemetry.replay.firmware_example import field_log, logged_params

    log, _ = field_log(kind, seconds, run)
    result = replay(log, "closed-loop", logged_params(), Thresholds({"*": False}))
    return {m.name: m.value for m in result.metrics}


def population(kind: str, runs: Sequence[int], seconds: float,
               progress: Callable[[str], None] | None = None) -> list[dict[str, float]]:
    out = []
    for i, run in enumerate(runs):
        out.append(replay_metrics(kind, run, seconds))
        if progress is not None:
            progress(f"{kind} {i + 1}/{len(runs)}")
    return out


def nominal_threshold(nominal: list[dict[str, float]], name: str) -> float:
    """The threshold :func:`~telemetry.replay.calibrate.choose_gates` would give ``name``
    (inf when a nominal value is missing or non-finite)."""
    v = np.abs([m.get(name, math.nan) for m in nominal])
    if not len(v) or not np.all(np.isfinite(v)):
        return math.inf
    return float(v.max() + MARGIN * np.ptp(v))


def calibrate(n: int, seconds: float, progress: Callable[[str], None] | None = None
              ) -> dict[str, object]:
    """The whole procedure (module docstring); JSON-ready."""
    cal, held = range(n), range(n, 2 * n)
    nom_c = population("nominal", cal, seconds, progress)
    chg_c = population("changed", cal, seconds, progress)
    tight = [name for name in CANDIDATES
             if nominal_threshold(nom_c, name) <= MAX_REL_DIFF]
    gates = choose_gates(nom_c, chg_c, tight) if tight else []
    nom_h = population("nominal", held, seconds, progress)
    chg_h = population("changed", held, seconds, progress)
    fall = Gate("closed_loop.fall_mismatch", 0.5, False, math.nan)
    return {
        "n": n, "seconds": seconds,
        "profile": profile(gates),
        "gates": [{"name": g.name, "threshold": g.threshold, "op": "<=|x|",
                   "calibration_detection": g.detection} for g in gates],
        "calibration": rates([*gates, fall], nom_c, chg_c),
        "held_out": rates([*gates, fall], nom_h, chg_h),
        "separation": separation([*nom_c, *nom_h], [*chg_c, *chg_h], CANDIDATES),
        "nominal_worst": {name: max(m.get(name, math.nan) for m in [*nom_c, *nom_h])
                          for name in CANDIDATES},
        "populations": {"calibration": {"nominal": nom_c, "changed": chg_c},
                        "held_out": {"nominal": nom_h, "changed": chg_h}},
    }


def profile(gates: Sequence[Gate]) -> dict[str, float | bool]:
    """The closed-loop field-log profile (the form of
    :data:`telemetry.replay.metrics.MEASURED_CLOSED_LOOP_THRESHOLDS`): every relative
    difference off but the chosen gates, thresholds rounded outward; the fall mismatch
    stays on."""
    out: dict[str, float | bool] = {"closed_loop.*.rel_diff": False}
    for g in gates:
        out[g.name] = rounded_outward(g.threshold, False)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m telemetry.replay.calibrate_closedloop",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=20, help="logs per kind and set")
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--dump", metavar="FILE", help="also write every log's metric values "
                    "(JSON: set -> kind -> list of {name: value})")
    args = ap.parse_args(argv)
    out = calibrate(args.n, args.seconds,
                    lambda s: print(f"calibrate: {s}", file=sys.stderr, flush=True))
    pops = out.pop("populations")
    if args.dump:
        from pathlib import Path

        Path(args.dump).write_text(json.dumps(pops), encoding="utf-8")
    if args.json:
        print(json.dumps(out))
        return 0
    print("MEASURED_CLOSED_LOOP_THRESHOLDS = {")
    for name, value in out["profile"].items():  # type: ignore[union-attr]
        print(f"    {name!r}: {value!r},")
    print("}")
    for g in out["gates"]:  # type: ignore[union-attr]
        print(f'{g["name"]} <= {g["threshold"]:.4g}: calibration detection '
              f'{100 * g["calibration_detection"]:.0f} %')
    print("worst nominal value (both sets) and separation (0.5 chance, 1 perfect):")
    worst = out["nominal_worst"]
    for d in out["separation"]:  # type: ignore[union-attr]
        print(f"  {d['name']}: worst nominal {worst[d['name']]:.3g}, separation "  # type: ignore[index]
              f"{d['separation']:.2f} (median nominal {d['nominal_median']:.3g}, "
              f"changed {d['changed_median']:.3g})")
    for key in ("calibration", "held_out"):
        r = out[key]
        print(f"{key} (with the fall mismatch): false alarms "  # type: ignore[index]
              f"{100 * r['false_alarm']:.0f} % of {r['nominal_logs']}, detection "  # type: ignore[index]
              f"{100 * r['detection']:.0f} % of {r['changed_logs']}")  # type: ignore[index]
    return 0


if __name__ == "__main__":
    sys.exit(main())
