"""Calibrate the closed-loop field-log thresholds on a population of simulated robots.

``python -m telemetry.replay.calibrate_closedloop [-n N] [--seconds S] [--json]`` is the
closed-loop sibling of :mod:`telemetry.replay.calibrate`, on the same populations: N
nominal firmware-style logs (robots as built) and N changed-robot logs (reaction wheel
10–20 % heavier, wheel friction 30–60 % higher), each on a *calibration* set (runs
``0..N-1``) and a *held-out* set (runs ``N..2N-1``), every one replayed in closed-loop
mode against the nominal twin (:func:`telemetry.replay.replay`, ungated).

The statistics' relative differences ``|twin - log| / |log|`` (:data:`CANDIDATES`) do
not separate changed robots from robots as built (the script prints each one's
separation, as :func:`telemetry.replay.calibrate.separation`), and a push the event
detector misses stays in the log's statistics, which moves a healthy robot's relative
difference up to 1 (the log's statistic then dwarfs the undisturbed twin's). So they
gate only gross differences: the amplitude statistics (:data:`GROSS`: RMS and peak
angles, wheel-speed envelopes) share one threshold, the worst nominal calibration value
among them plus :data:`~telemetry.replay.calibrate.MARGIN` of it, rounded up to a
multiple of :data:`ROUND_TO`; a relative difference above 1 means a twin more than twice
as agitated as the log, which no missed push explains. The spectral peak and the
recovery time are reported only (an argmax over a flat spectrum, a time quantized by the
band it is measured against). ``closed_loop.fall_mismatch`` gates as always. The
held-out set gives the false-alarm and detection rates docs/replay.md quotes.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence

from telemetry.replay.calibrate import (
    MARGIN,
    Gate,
    population_parser,
    rates,
    separation,
    stderr_progress,
    take_populations,
)
from telemetry.replay.metrics import Thresholds

STATISTICS: tuple[str, ...] = (
    *(f"{kind}_{angle}" for kind in ("rms", "peak", "recovery", "spectral_peak")
      for angle in ("roll", "pitch")),
    "envelope_rw_speed", "envelope_wheel_speed")
"""The closed-loop statistics (:mod:`telemetry.replay.closedloop`)."""
CANDIDATES: tuple[str, ...] = tuple(f"closed_loop.{s}.rel_diff" for s in STATISTICS)
"""The closed-loop relative differences."""
GROSS: tuple[str, ...] = tuple(c for c in CANDIDATES
                               if c.split(".")[1].startswith(("rms", "peak", "envelope")))
"""The amplitude statistics that share the gross threshold."""
ROUND_TO = 0.5
"""The gross threshold is rounded up to a multiple of this."""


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


def gross_threshold(nominal: list[dict[str, float]]) -> float:
    """The shared gross threshold (module docstring) from nominal logs."""
    worst = max(abs(m.get(name, math.nan)) for m in nominal for name in GROSS)
    return math.ceil((1.0 + MARGIN) * worst / ROUND_TO) * ROUND_TO


def calibrate(n: int, seconds: float, progress: Callable[[str], None] | None = None
              ) -> dict[str, object]:
    """The whole procedure (module docstring); JSON-ready."""
    cal, held = range(n), range(n, 2 * n)
    nom_c = population("nominal", cal, seconds, progress)
    chg_c = population("changed", cal, seconds, progress)
    thr = gross_threshold(nom_c)
    gates = [Gate(name, thr, False, math.nan) for name in GROSS]
    gates.append(Gate("closed_loop.fall_mismatch", 0.5, False, math.nan))
    nom_h = population("nominal", held, seconds, progress)
    chg_h = population("changed", held, seconds, progress)
    pops = {"calibration": (nom_c, chg_c), "held_out": (nom_h, chg_h)}
    return {
        "n": n, "seconds": seconds, "gross_threshold": thr,
        "profile": profile(thr),
        "calibration": rates(gates, nom_c, chg_c),
        "held_out": rates(gates, nom_h, chg_h),
        "separation": separation([*nom_c, *nom_h], [*chg_c, *chg_h], CANDIDATES),
        "worst": {key: {kind: {name: max(m.get(name, math.nan) for m in logs)
                               for name in CANDIDATES}
                        for kind, logs in zip(("nominal", "changed"), sets, strict=True)}
                  for key, sets in pops.items()},
        "falls": {key: {"log": sum(m["closed_loop.log_fell"] for m in [*a, *b]),
                        "twin": sum(m["closed_loop.twin_fell"] for m in [*a, *b])}
                  for key, (a, b) in pops.items()},
        "populations": {key: {"nominal": a, "changed": b} for key, (a, b) in pops.items()},
    }


def profile(threshold: float) -> dict[str, float | bool]:
    """The closed-loop field-log profile (the form of
    :data:`telemetry.replay.metrics.MEASURED_CLOSED_LOOP_THRESHOLDS`): the relative
    differences off but the amplitude statistics at the gross threshold (the fall
    mismatch keeps its default)."""
    out: dict[str, float | bool] = {"closed_loop.*.rel_diff": False}
    for name in GROSS:
        out[name] = threshold
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = population_parser("python -m telemetry.replay.calibrate_closedloop",
                           __doc__.splitlines()[0])
    args = ap.parse_args(argv)
    out = calibrate(args.n, args.seconds, stderr_progress("calibrate"))
    take_populations(out, args.dump)
    if args.json:
        print(json.dumps(out))
        return 0
    print("MEASURED_CLOSED_LOOP_THRESHOLDS = {")
    for name, value in out["profile"].items():  # type: ignore[union-attr]
        print(f"    {name!r}: {value!r},")
    print("}")
    worst = out["worst"]
    print("worst value: nominal calibration / held out, changed calibration / held out; "
          "separation over both sets (0.5 chance, 1 perfect):")
    for d in out["separation"]:  # type: ignore[union-attr]
        name = d["name"]
        w = [worst[k][kind][name] for kind in ("nominal", "changed")  # type: ignore[index]
             for k in ("calibration", "held_out")]
        print(f"  {name}: {w[0]:.3g} / {w[1]:.3g}, {w[2]:.3g} / {w[3]:.3g}; separation "
              f"{d['separation']:.2f} (median nominal {d['nominal_median']:.3g}, changed "
              f"{d['changed_median']:.3g})")
    for key in ("calibration", "held_out"):
        r = out[key]
        print(f"{key}: false alarms {100 * r['false_alarm']:.0f} % of "  # type: ignore[index]
              f"{r['nominal_logs']}, detection {100 * r['detection']:.0f} % of "  # type: ignore[index]
              f"{r['changed_logs']}; falls (log, twin) "  # type: ignore[index]
              f"{out['falls'][key]['log']:.0f}, {out['falls'][key]['twin']:.0f}")  # type: ignore[index]
    return 0


if __name__ == "__main__":
    sys.exit(main())
