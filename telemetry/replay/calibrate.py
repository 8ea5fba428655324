"""Calibrate the field-log thresholds on a population of simulated robots.

``python -m telemetry.replay.calibrate [-n N] [--seconds S] [--reference R] [--json]
[--dump FILE] [--populations FILE] [--held-out-from RUN]`` makes N nominal
firmware-style logs (robots as built, :func:`telemetry.replay.firmware_example.built_robot`:
a few percent on masses and inertias, tens of percent on friction; GY-86 noise and
biases; the firmware's own estimate; a push near 8 s) and N changed-robot logs
(:func:`~telemetry.replay.firmware_example.changed_robot`: reaction wheel 10–20 % heavier,
wheel friction 30–60 % higher), each on two disjoint sets of run numbers:
*calibration* (runs ``0..N-1``) and *held out* (runs ``N..2N-1``). Every log is replayed
in plant mode against the nominal twin (:func:`telemetry.replay.replay`), from the
smoothed reference state by default (``--reference measured``: the older rebuild from
encoder differences and the firmware's estimate).

On the calibration set, per candidate metric (:data:`CANDIDATES`), the threshold is the
worst nominal value less a margin of :data:`MARGIN` of the nominal spread (so every
nominal calibration log passes it), and its detection rate is the fraction of changed
logs beyond it. Metrics are added greedily, best detection first (ties: the larger
clearance, :func:`choose_gates`), while each raises the combined detection, up to
:data:`MAX_GATES`. A log without a gated metric (the reaction wheel's balance of a log
that cannot give it) counts as replay judges it: not failed by the absence. Then the
held-out set gives the rates the docs quote: the false-alarm rate (nominal logs failing
any chosen gate) and the detection rate (changed logs failing at least one). Progress
goes to stderr; the result (chosen thresholds and both sets' rates) to stdout.
``--populations FILE`` takes every log's values from an earlier ``--dump`` instead of
replaying; ``--held-out-from RUN`` replays the held-out set from run RUN on (with
``--populations``: a fresh held-out set for the same calibration set).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from telemetry.replay.metrics import Thresholds, at_least

CANDIDATES: tuple[str, ...] = tuple(
    [f"plant.{ch}.h{h}ms.{stat}" for ch in ("rw_speed", "roll_rate", "roll", "pitch",
                                            "pitch_rate", "wheel_speed")
     for h in (50, 100, 200) for stat in ("fit_pct", "rmse")]
    + [f"sensors.{ch}.fit_pct" for ch in ("gyro_x", "gyro_y", "enc_rw", "enc_wheel")]
    + [f"plant.rw_balance.{q}_pct" for q in ("inertia", "friction")]
    + ["align.lag_ms"])
"""Metrics a field-log threshold may gate: the plant predictions, the sensor
comparison, the reaction wheel's momentum balance (:mod:`telemetry.replay.balance`: the
estimate against the twin's), the lag. The balance's ``*_gap_pct`` (the twin's value's
distance outside the estimate's 95 % interval) is reported, not a candidate: chosen in
a first calibration run (it ties with ``inertia_pct`` on detection), its tolerance came
out below the build spread and it failed 16 % of the held-out nominal logs
(docs/replay.md)."""
MARGIN = 0.25
"""Threshold = worst nominal value, moved outward by this fraction of the nominal range."""
MAX_GATES = 2


@dataclass(frozen=True)
class Gate:
    name: str
    threshold: float
    at_least: bool
    detection: float

    def fails(self, value: float) -> bool:
        if not math.isfinite(value):
            return True
        return value < self.threshold if self.at_least else abs(value) > self.threshold

    def fails_log(self, metrics: dict[str, float]) -> bool:
        """Whether a log's metric values fail this gate as replay would judge them: a
        NaN value fails, an absent metric (one the log cannot have, e.g. the balance
        of a log with too few usable windows) is not gated."""
        return self.name in metrics and self.fails(metrics[self.name])


PUSH_FOUND_S = 0.1
"""A disturbance reported this close [s] to the simulated push's start finds it."""


def replay_metrics(kind: str, run: int, seconds: float, reference: str = "auto"
                   ) -> dict[str, float]:
    """Plant-replay metric values of one simulated firmware log (ungated), plus
    ``events.push_found`` (1 when a disturbance is reported within :data:`PUSH_FOUND_S`
    of the push, which the log's time base puts at the run's push time; NaN when the log
    is shorter than that), ``events.spurious`` (disturbances reported elsewhere), and
    the detector's scores (:class:`telemetry.replay.events.Events`): ``events.push_score``
    (the found push's peak; NaN when not found) and ``events.other_score`` (the largest
    elsewhere: a spurious disturbance's peak, or the quiet rows' largest)."""
    from telemetry.replay import replay
    from telemetry.replay.firmware_example import field_log, logged_params

    log, run_info = field_log(kind, seconds, run)
    ungated = Thresholds({"*": False})
    result = replay(log, "plant", logged_params(), ungated, reference=reference)
    out = {m.name: m.value for m in result.metrics}
    ev = result.events
    found = [abs(t - run_info.push_t_s) <= PUSH_FOUND_S for t in ev["disturbances_s"]]
    out["events.push_found"] = float(any(found)) if run_info.push_t_s < seconds else math.nan
    out["events.spurious"] = float(len(found) - sum(found))
    peaks = ev["peak_scores"]
    out["events.push_score"] = max((s for s, f in zip(peaks, found, strict=True) if f),
                                   default=math.nan)
    quiet = ev["quiet_peak_score"]
    out["events.other_score"] = max([s for s, f in zip(peaks, found, strict=True) if not f]
                                    + ([quiet] if quiet is not None else []),
                                    default=math.nan)
    return out


def population(kind: str, runs: Sequence[int], seconds: float,
               progress: Callable[[str], None] | None = None, reference: str = "auto"
               ) -> list[dict[str, float]]:
    out = []
    for i, run in enumerate(runs):
        out.append(replay_metrics(kind, run, seconds, reference))
        if progress is not None:
            progress(f"{kind} {i + 1}/{len(runs)}")
    return out


def choose_gates(nominal: list[dict[str, float]], changed: list[dict[str, float]],
                 candidates: Sequence[str] = CANDIDATES) -> list[Gate]:
    """Greedy choice of gates on the calibration set (module docstring).

    A candidate's threshold comes from the nominal logs that have the metric (it is
    left out when none has it, or when one has it non-finite: that log would fail).
    Of two candidates that catch as many changed logs, the one with the larger
    *clearance* goes first: the distance of the nearest caught changed log beyond the
    threshold, in units of the nominal spread (how far a changed robot stays from the
    gate, as robots as built spread)."""
    singles: list[tuple[Gate, np.ndarray, float]] = []
    for name in candidates:
        nom = np.array([m[name] for m in nominal if name in m])
        if not len(nom) or not np.all(np.isfinite(nom)):
            continue
        low = at_least(name)
        v = nom if low else np.abs(nom)
        spread = float(np.ptp(v))
        thr = float(v.min() - MARGIN * spread) if low else float(v.max() + MARGIN * spread)
        gate = Gate(name, thr, low, 0.0)
        hits = np.array([gate.fails_log(c) for c in changed], dtype=bool)
        beyond = [(thr - c[name]) if low else (abs(c[name]) - thr)
                  for c, hit in zip(changed, hits, strict=True)
                  if hit and math.isfinite(c[name])]
        clearance = min(beyond) / spread if beyond and spread > 0 else 0.0
        singles.append((Gate(name, thr, low, float(hits.mean()) if len(hits) else 0.0),
                        hits, clearance))
    singles.sort(key=lambda g: (-g[0].detection, -g[2]))
    chosen: list[Gate] = []
    caught = np.zeros(len(changed), dtype=bool)
    for gate, hits, _ in singles:
        if len(chosen) == MAX_GATES or caught.all():
            break
        if (hits & ~caught).any():
            chosen.append(gate)
            caught |= hits
    return chosen


def rates(gates: Sequence[Gate], nominal: list[dict[str, float]],
          changed: list[dict[str, float]]) -> dict[str, float]:
    """False-alarm rate on ``nominal``, detection rate on ``changed``, for the gates; and
    how often the event detector found the push (``push_found``, over logs long enough
    to have one) and reported one elsewhere (``spurious_per_log``), the smallest score
    of a found push (``push_score_min``) and the largest elsewhere
    (``other_score_max``): where the detector's threshold may lie. A log without a
    gated metric is judged as replay judges it (:meth:`Gate.fails_log`); how many logs
    lacked one is ``without_a_gated_metric``."""
    def fails(m: dict[str, float]) -> bool:
        return any(g.fails_log(m) for g in gates)

    logs = [*nominal, *changed]
    pushes = [m["events.push_found"] for m in logs
              if math.isfinite(m.get("events.push_found", math.nan))]
    return {"false_alarm": float(np.mean([fails(m) for m in nominal])),
            "detection": float(np.mean([fails(m) for m in changed])),
            "nominal_logs": len(nominal), "changed_logs": len(changed),
            "without_a_gated_metric": sum(not all(g.name in m for g in gates) for m in logs),
            "push_found": float(np.mean(pushes)) if pushes else math.nan,
            "spurious_per_log": float(np.mean([m.get("events.spurious", 0.0) for m in logs])),
            "push_score_min": _extreme(logs, "events.push_score", min),
            "other_score_max": _extreme(logs, "events.other_score", max)}


def _extreme(logs: list[dict[str, float]], name: str,
             pick: Callable[[list[float]], float]) -> float:
    """``pick`` (min or max) of a metric's finite values over the logs; NaN if none."""
    values = [m[name] for m in logs if math.isfinite(m.get(name, math.nan))]
    return float(pick(values)) if values else math.nan


def separation(nominal: list[dict[str, float]], changed: list[dict[str, float]],
               candidates: Sequence[str] = CANDIDATES) -> list[dict[str, float | str]]:
    """Per candidate, how well it tells the two kinds apart: the probability that a
    changed log's value lies beyond a nominal one's, in whichever direction is larger
    (0.5: chance, 1: every changed log beyond every nominal one), with both medians;
    best first."""
    out: list[dict[str, float | str]] = []
    for name in candidates:
        a = np.array([m[name] for m in nominal if name in m])
        b = np.array([m[name] for m in changed if name in m])
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))) or not (len(a) and len(b)):
            continue
        above = float(np.mean(b[:, None] > a[None, :]) + 0.5 * np.mean(b[:, None] == a[None, :]))
        out.append({"name": name, "separation": max(above, 1.0 - above),
                    "nominal_median": float(np.median(a)),
                    "changed_median": float(np.median(b))})
    return sorted(out, key=lambda d: -float(d["separation"]))


def calibrate(n: int, seconds: float, progress: Callable[[str], None] | None = None,
              reference: str = "auto", populations: dict | None = None,
              held_out_from: int | None = None) -> dict[str, object]:
    """The whole procedure (module docstring); JSON-ready. ``reference``: the plant
    replay's reference state (``"auto"``: the smoothed state for these logs;
    ``"measured"`` calibrates :data:`~telemetry.replay.metrics.MEASURED_PLANT_THRESHOLDS`).
    ``populations``: every log's metric values as a ``--dump`` wrote them, instead of
    replaying the logs (the choice and the rates again, in seconds); ``held_out_from``:
    the held-out set is runs ``held_out_from ..`` (default ``n``), replayed even with
    ``populations`` (a fresh held-out set for a calibration set already replayed)."""
    if populations is not None:
        nom_c, chg_c = (populations["calibration"][k] for k in ("nominal", "changed"))
        n = len(nom_c)
    else:
        cal = range(n)
        nom_c = population("nominal", cal, seconds, progress, reference)
        chg_c = population("changed", cal, seconds, progress, reference)
    start = n if held_out_from is None else held_out_from
    if populations is not None and held_out_from is None:
        nom_h, chg_h = (populations["held_out"][k] for k in ("nominal", "changed"))
    else:
        held = range(start, start + n)
        nom_h = population("nominal", held, seconds, progress, reference)
        chg_h = population("changed", held, seconds, progress, reference)
    gates = choose_gates(nom_c, chg_c)
    return {
        "n": n, "seconds": seconds, "reference": reference,
        "held_out_runs": [start, start + n - 1],
        "profile": profile(gates),
        "gates": [{"name": g.name, "threshold": g.threshold,
                   "op": ">=" if g.at_least else "<=|x|",
                   "calibration_detection": g.detection} for g in gates],
        "calibration": rates(gates, nom_c, chg_c),
        "held_out": rates(gates, nom_h, chg_h),
        "current_defaults_held_out": rates(current_gates(reference), nom_h, chg_h),
        "separation": separation([*nom_c, *nom_h], [*chg_c, *chg_h]),
        "populations": {"calibration": {"nominal": nom_c, "changed": chg_c},
                        "held_out": {"nominal": nom_h, "changed": chg_h}},
    }


def profile(gates: Sequence[Gate]) -> dict[str, float | bool]:
    """The field-log profile these gates make (the form of
    :data:`telemetry.replay.metrics.SMOOTHED_PLANT_THRESHOLDS`): every candidate off, the
    chosen ones on, thresholds rounded outward (one decimal from 10 up, else four
    significant digits)."""
    out: dict[str, float | bool] = {"plant.*": False, "sensors.*": False,
                                    "align.lag_ms": False}
    for g in gates:
        out[g.name] = rounded_outward(g.threshold, g.at_least)
    return out


def rounded_outward(value: float, low: bool) -> float:
    """``value`` rounded away from the passing side (down for an at-least gate)."""
    small = value != 0 and abs(value) < 10  # then four significant digits
    digits = 3 - math.floor(math.log10(abs(value))) if small else 1
    scale = 10.0 ** digits
    return (math.floor if low else math.ceil)(value * scale) / scale


def current_gates(reference: str = "auto") -> list[Gate]:
    """The field-log gates now in :data:`telemetry.replay.metrics.SMOOTHED_PLANT_THRESHOLDS`
    (``reference`` ``"measured"``: ``MEASURED_PLANT_THRESHOLDS``), with ``align``."""
    prof = (Thresholds().measured_profile() if reference == "measured"
            else Thresholds().smoothed_profile())
    out = []
    for name in CANDIDATES:
        thr = prof.lookup(name)
        if thr is not None:
            out.append(Gate(name, thr, at_least(name), math.nan))
    return out


def population_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The options every population script shares: ``-n``, ``--seconds``, ``--json``,
    ``--dump``."""
    ap = argparse.ArgumentParser(prog=prog, description=description)
    ap.add_argument("-n", type=int, default=20, help="logs per kind and set")
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--dump", metavar="FILE", help="also write every log's metric values "
                    "(JSON: set -> kind -> list of {name: value})")
    return ap


def stderr_progress(label: str) -> Callable[[str], None]:
    """A progress callback printing ``label: message`` lines on stderr."""
    return lambda s: print(f"{label}: {s}", file=sys.stderr, flush=True)


def take_populations(out: dict[str, object], dump: str | None) -> None:
    """Remove the per-log values from ``out``; write them to ``dump`` when given."""
    pops = out.pop("populations")
    if dump:
        Path(dump).write_text(json.dumps(pops), encoding="utf-8")


def main(argv: Sequence[str] | None = None) -> int:
    ap = population_parser("python -m telemetry.replay.calibrate", __doc__.splitlines()[0])
    ap.add_argument("--reference", choices=("auto", "measured"), default="auto",
                    help="plant replay's reference state (auto: the smoothed state)")
    ap.add_argument("--populations", metavar="FILE", help="the logs' metric values from "
                    "an earlier --dump instead of replaying them (-n and --seconds are "
                    "then the dump's)")
    ap.add_argument("--held-out-from", type=int, metavar="RUN", help="held-out set: "
                    "runs RUN .. RUN+N-1 (default N), replayed also with --populations")
    args = ap.parse_args(argv)
    pops = None
    if args.populations:
        pops = json.loads(Path(args.populations).read_text(encoding="utf-8"))
    out = calibrate(args.n, args.seconds, stderr_progress("calibrate"), args.reference, pops,
                    args.held_out_from)
    take_populations(out, args.dump)
    if args.json:
        print(json.dumps(out))
    else:
        profile = ("MEASURED" if args.reference == "measured" else "SMOOTHED")
        print(f"{profile}_PLANT_THRESHOLDS = {{")
        for name, value in out["profile"].items():  # type: ignore[union-attr]
            print(f"    {name!r}: {value!r},")
        print("}")
        for g in out["gates"]:  # type: ignore[union-attr]
            print(f'{g["name"]} {g["op"]} {g["threshold"]:.4g}: calibration detection '
                  f'{100 * g["calibration_detection"]:.0f} %')
        print("separation over both sets (0.5 chance, 1 perfect), best first:")
        for d in out["separation"][:8]:  # type: ignore[index]
            print(f"  {d['name']}: {d['separation']:.2f} (median nominal "
                  f"{d['nominal_median']:.4g}, changed {d['changed_median']:.4g})")
        for key in ("calibration", "held_out", "current_defaults_held_out"):
            r = out[key]
            print(f"{key}: false alarms {100 * r['false_alarm']:.0f} % of "  # type: ignore[index]
                  f"{r['nominal_logs']}, detection {100 * r['detection']:.0f} % of "  # type: ignore[index]
                  f"{r['changed_logs']}; push found in {100 * r['push_found']:.0f} % of "  # type: ignore[index]
                  f"the logs, {r['spurious_per_log']:.2f} spurious disturbances per log "  # type: ignore[index]
                  f"(push scores from {r['push_score_min']:.1f}, elsewhere up to "  # type: ignore[index]
                  f"{r['other_score_max']:.1f}); "  # type: ignore[index]
                  f"{r['without_a_gated_metric']} logs without a gated metric")  # type: ignore[index]
    return 0


if __name__ == "__main__":
    sys.exit(main())
