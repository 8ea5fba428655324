"""Numbers and the figure of docs/sensors-and-control.md.

    /tmp/venv/bin/python benchmarks/sensors_report.py [--out docs]

1. Each controller on the paper's scenarios with sensors on (and ideal), seeds 0..4:
   Markdown table on stdout.
2. Backlash sweep (both gearboxes, LQR, GY-86, paper initial tilt, seed 3): RMS roll and
   pitch against the band, written as ``backlash.png`` in ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from twin.loop import simulate
from twin.metrics import estimator_rms_deg
from twin.params import Params
from twin.scenario import Initial, Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
TILT = Scenario(name="paper-fig4-initial-tilt",
                initial=Initial(roll=np.radians(-5.0), pitch=np.radians(5.0)))


def controller_table(seeds: range) -> str:
    push = load_scenario(ROOT / "examples/scenarios/paper_fig7_diagonal_push.toml")
    lines = ["| controller | sensors | scenario | balanced (of seeds) | RMS roll deg (t>1 s) "
             "| RMS pitch deg (t>1 s) | est. RMS roll deg | est. RMS pitch deg |",
             "|---|---|---|---|---|---|---|---|"]
    for scen, secs in ((TILT, 5.0), (push, 6.0)):
        for c in ("lqr", "pid", "survey-lqr"):
            for s in ("gy86", "ideal"):
                ok, rr, rp, er, ep = 0, [], [], [], []
                for seed in seeds:
                    r = simulate(seconds=secs, controller=c, sensors=s, seed=seed,
                                        scenario=scen)
                    ok += not r.fell
                    tail = r.rows[100:] if not r.fell else r.rows
                    rr.append(np.degrees(np.sqrt(np.mean(tail["true_roll"] ** 2))))
                    rp.append(np.degrees(np.sqrt(np.mean(tail["true_pitch"] ** 2))))
                    e = estimator_rms_deg(r.rows)
                    er.append(e["roll"])
                    ep.append(e["pitch"])
                note = "" if ok == len(seeds) else " (fell: RMS until the fall)"
                lines.append(f"| {c} | {s} | {scen.name} | {ok}/{len(seeds)} | "
                             f"{np.mean(rr):.2f}{note} | {np.mean(rp):.2f} | {np.mean(er):.2f} | "
                             f"{np.mean(ep):.2f} |")
    return "\n".join(lines)


def backlash_sweep(out: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bands = [0.0, 0.5, 1.0, 2.0, 4.0, 6.0, 8.0]
    roll, pitch, series = [], [], {}
    for b in bands:
        p = Params().replace({"actuation.backlash_rw_deg": b, "actuation.backlash_wheel_deg": b})
        rows = simulate(p, seconds=6.0, seed=3, scenario=TILT).rows
        roll.append(np.degrees(np.sqrt(np.mean(rows["true_roll"][100:] ** 2))))
        pitch.append(np.degrees(np.sqrt(np.mean(rows["true_pitch"][100:] ** 2))))
        if b in (0.0, 6.0):
            series[b] = rows
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(bands, roll, "o-", label="roll")
    a1.plot(bands, pitch, "s-", label="pitch")
    a1.set_xlabel("backlash band, both gearboxes [deg]")
    a1.set_ylabel("RMS angle, t > 1 s [deg]")
    a1.legend()
    a1.grid(True)
    for b, rows in series.items():
        t = rows["t_us"] * 1e-6
        a2.plot(t, np.degrees(rows["true_pitch"]), label=f"pitch, {b:g} deg backlash")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("pitch [deg]")
    a2.legend()
    a2.grid(True)
    fig.suptitle("LQR, GY-86 sensors, released from roll -5, pitch +5 deg (seed 3)")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "backlash.png", dpi=100)
    plt.close(fig)
    return "\n".join(f"| {b:g} | {r:.2f} | {q:.2f} |" for b, r, q in zip(bands, roll, pitch,
                                                                         strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description="numbers for docs/sensors-and-control.md")
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    print(controller_table(range(args.seeds)))
    print()
    print("| backlash deg | RMS roll deg | RMS pitch deg |\n|---|---|---|")
    print(backlash_sweep(Path(args.out)))


if __name__ == "__main__":
    main()
