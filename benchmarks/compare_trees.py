"""One benchmark, two source trees, one run: the before/after figures of a change.

    PYTHONPATH=. python benchmarks/compare_trees.py OLD_TREE NEW_TREE \\
        [--rounds 3] [--script benchmarks/bench_closed_loop.py] [-- ARGS...]

``OLD_TREE`` and ``NEW_TREE`` are checkouts of the repository (for example
``git worktree add /tmp/old COMMIT``). Each round runs each tree's own copy of
``--script`` once (in a subprocess, with that tree first on ``PYTHONPATH``; old then new
in odd rounds, new then old in even ones), so a slow spell of a shared machine hits both
and neither always runs first; the script must print
one JSON object as its last line (``bench_closed_loop.py``, ``bench_replay.py --json``).
Per numeric key the figure kept is the best over the rounds: the highest for keys that
are rates (``*_rt_factor``, ``*_x_realtime*``), the lowest otherwise (times); ratios and
percentages the script derives within one run (``*_over_*``, ``*_pct_*``) are left
out. Prints one JSON object: ``{"old": {...}, "new": {...}, "new_over_old": {...}}``.

``--cpu-clock`` times by the CPU time of the benchmark's main thread instead of the wall
clock (``time.perf_counter`` replaced by ``time.thread_time`` before the script runs, in
both trees alike): on a machine shared with other busy processes the wall clock also
counts their turns on the cores, which swamps differences of a few percent. PyBullet and
the twin run on that one thread, so its CPU time is the work done. The process's CPU
time would also count OpenBLAS's worker threads, which in trees whose LQR design does
not limit them (``twin.controllers.serial_blas``) spin for a while after SciPy's Riccati
solve, as much CPU time as the machine's load leaves them: enough to swamp a first
run's difference.

Each tree runs its own copy of ``--script``, so the copies must time the same work:
``bench_closed_loop.py``'s docstring says what its first run counts and why. On a busy
machine (load average 10–14 on 2 cores) a figure moved by up to 20 % from one invocation
to the next: the same stepping code in both trees, ``bare_rt_factor``, came out
0.90–1.20 in six invocations of ``--rounds 3`` and ``5``. Give several invocations, and
set each loop's figure against ``replay_rt_factor`` of the same tree.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

RATE_MARKERS = ("rt_factor", "x_realtime")
"""Key fragments of figures where more is better."""
DERIVED_MARKERS = ("_over_", "_pct_")
"""Key fragments of figures computed from others within one run (ratios, percentages):
not kept, their best over rounds means nothing; compute them from the kept figures."""


CPU_CLOCK = ("import runpy, sys, time; time.perf_counter = time.thread_time; "
             "sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')")
"""Runs a script with ``time.perf_counter`` replaced by its main thread's CPU time."""


def run_once(tree: Path, script: str, args: list[str], cpu_clock: bool) -> dict[str, float]:
    """The benchmark's JSON result, run in ``tree`` with ``tree``'s packages."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    command = [sys.executable, *(["-c", CPU_CLOCK] if cpu_clock else []), script, *args]
    out = subprocess.run(command, cwd=tree, env=env, check=True, capture_output=True,
                         text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def better(key: str, a: float, b: float) -> float:
    """The better of two figures of ``key``."""
    return max(a, b) if any(m in key for m in RATE_MARKERS) else min(a, b)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--script", default="benchmarks/bench_closed_loop.py")
    ap.add_argument("--cpu-clock", action="store_true",
                    help="time by the main thread's CPU time, not the wall clock")
    argv = sys.argv[1:]
    split = argv.index("--") if "--" in argv else len(argv)
    ns = ap.parse_args(argv[:split])
    args = argv[split + 1:]
    best: dict[str, dict[str, float]] = {"old": {}, "new": {}}
    for r in range(ns.rounds):
        trees = (("old", ns.old), ("new", ns.new))
        for name, tree in trees if r % 2 == 0 else trees[::-1]:
            print(f"round {r + 1}/{ns.rounds}: {name} tree", file=sys.stderr)
            for key, value in run_once(tree.resolve(), ns.script, args, ns.cpu_clock).items():
                if isinstance(value, (int, float)) and not any(
                        m in key for m in DERIVED_MARKERS):
                    seen = best[name].get(key)
                    best[name][key] = value if seen is None else better(key, seen, value)
    ratio = {k: round(best["new"][k] / v, 3) for k, v in best["old"].items()
             if k in best["new"] and v}
    print(json.dumps({**best, "new_over_old": ratio}))


if __name__ == "__main__":
    main()
