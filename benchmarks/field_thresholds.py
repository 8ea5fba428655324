"""Field-log plant thresholds: nominal minimum and changed-robot maximum of each fit.

    PYTHONPATH=. python benchmarks/field_thresholds.py [--reference smoothed|measured]
        [--nominal-seeds 1-10] [--perturbed-seeds 1,2,3,4,5,7] [--check-seeds 11-20]
        [--json]

Emulator journals (``telemetry.replay.example``: the nominal robot with ``--nominal``,
else the example's changed robot) are replayed in plant mode against the nominal twin
with the given reference state. Per ``*.fit_pct`` metric at the 50–200 ms horizons
(the 10 ms one is mostly sensor noise) and per sensor comparison: the nominal minimum,
the changed robot's maximum, and the threshold the rule of docs/replay.md gives (gate
where the nominal minimum beats the changed maximum by at least 3 points, at the
midpoint rounded down to 0.5). Then every check seed's nominal journal (not used for
the thresholds) is replayed with those thresholds and must pass.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

from telemetry.replay import load_log, replay
from telemetry.replay.example import make_example
from telemetry.replay.metrics import Thresholds
from twin.params import Params

GAP = 3.0
"""Points by which the nominal minimum must beat the changed robot's maximum."""


def seeds(text: str) -> list[int]:
    """``"1-10"`` or ``"1,2,5"`` -> seeds."""
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def gated_candidates(names: list[str]) -> list[str]:
    return [n for n in names if n.endswith(".fit_pct") and ".h10ms." not in n
            and (n.startswith("plant.") or n.startswith("sensors."))]


def fits(journal: Path, reference: str) -> dict[str, float]:
    r = replay(load_log(journal), "plant", Params(), reference=reference)
    return {m.name: m.value for m in r.metrics}


def run(reference: str, nominal: list[int], perturbed: list[int], check: list[int]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        def journal(seed: int, changed: bool) -> Path:
            path = Path(tmp) / f"{'changed' if changed else 'nominal'}-{seed}.journal"
            print(f"  {path.name}", file=sys.stderr)
            make_example(path, seed=seed, perturbed=changed)
            return path

        nom = [fits(journal(s, False), reference) for s in nominal]
        per = [fits(journal(s, True), reference) for s in perturbed]
        table = {}
        for name in gated_candidates(sorted(nom[0])):
            lo = min(f[name] for f in nom)
            hi = max(f[name] for f in per)
            threshold = math.floor((lo + hi) / 2 * 2) / 2 if lo - hi >= GAP else None
            table[name] = {"nominal_min": lo, "perturbed_max": hi, "threshold": threshold}
        gates = {k: v["threshold"] for k, v in table.items() if v["threshold"] is not None}
        failed = {}
        check_min = dict.fromkeys(gates, math.inf)
        for s in check:
            log = load_log(journal(s, False))
            r = replay(log, "plant", Params(), Thresholds().with_overrides(
                {"plant.*": False, "sensors.*": False, **gates}), reference=reference)
            failed[s] = [m.name for m in r.failed]
            for name in gates:
                check_min[name] = min(check_min[name], r.metric(name).value)
    return {"reference": reference, "metrics": table, "gates": gates, "check_failed": failed,
            "check_min": check_min}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", default="smoothed", choices=("smoothed", "measured"))
    ap.add_argument("--nominal-seeds", default="1-10")
    ap.add_argument("--perturbed-seeds", default="1,2,3,4,5,7")
    ap.add_argument("--check-seeds", default="11-20")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = run(args.reference, seeds(args.nominal_seeds), seeds(args.perturbed_seeds),
              seeds(args.check_seeds))
    if args.json:
        print(json.dumps(res))
        return
    print(f"reference {args.reference}: nominal min / changed max [%] -> threshold")
    for name, d in res["metrics"].items():
        t = f">= {d['threshold']:g}" if d["threshold"] is not None else "-"
        print(f"  {name:34s} {d['nominal_min']:7.1f} / {d['perturbed_max']:7.1f}  {t}")
    for name, lo in res["check_min"].items():
        print(f"  check seeds' minimum {name}: {lo:.1f}")
    bad = {s: f for s, f in res["check_failed"].items() if f}
    print(f"check seeds: {len(res['check_failed']) - len(bad)} of "
          f"{len(res['check_failed'])} nominal journals pass" + (f"; failed {bad}" if bad else ""))


if __name__ == "__main__":
    main()
