"""The study's tables: one row per run, one row per point, and the timings apart.

Tables are plain column dicts (name -> list), written as Parquet when pyarrow is
installed (the ``parquet`` extra) and as CSV otherwise. The run table holds only what the
spec determines, so it is identical whatever the backend, worker count or resume history;
wall-clock times and worker names go to ``timing.csv``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.study.runmetrics import METRICS
from twin.study.spec import RUN_SETTINGS, RunSpec, Spec
from twin.study.stats import wilson_interval

Table = dict[str, list[Any]]

SUMMARY_METRICS: tuple[str, ...] = tuple(m for m in METRICS
                                         if m not in ("balanced", "simulated_s"))
"""Figures the point summary reduces to a median and a 10–90 % band."""


def runs_table(spec: Spec, runs: Sequence[RunSpec],
               records: dict[int, dict[str, Any]]) -> Table:
    """The per-run table, sorted by run id; ``records`` maps run id to its record."""
    varied = [n for n in spec.varied if n not in RUN_SETTINGS]
    cols: Table = {k: [] for k in ("run_id", "point_id", "seed_index", "seed", "label",
                                   *varied, *RUN_SETTINGS, "status", "error", *METRICS,
                                   "overrides", "settings")}
    for run in sorted(runs, key=lambda r: r.run_id):
        rec = records[run.run_id]
        cols["run_id"].append(run.run_id)
        cols["point_id"].append(run.point_id)
        cols["seed_index"].append(run.seed_index)
        cols["seed"].append(run.seed)
        cols["label"].append(run.label)
        for n in varied:
            cols[n].append(run.values[n])
        for n in RUN_SETTINGS:
            cols[n].append(run.settings[n])
        cols["status"].append(rec["status"])
        cols["error"].append(rec["error"])
        for m in METRICS:
            v = rec.get(m)
            cols[m].append(math.nan if v is None else float(v))
        cols["overrides"].append(json.dumps(run.overrides, sort_keys=True))
        cols["settings"].append(json.dumps(run.settings, sort_keys=True))
    return cols


def timing_table(records: dict[int, dict[str, Any]]) -> Table:
    """Wall time and worker of each run (not part of any comparison)."""
    ids = sorted(records)
    return {"run_id": ids,
            "wall_s": [float(records[i].get("wall_s", math.nan)) for i in ids],
            "worker": [str(records[i].get("worker", "")) for i in ids]}


def summary_table(spec: Spec, table: Table) -> Table:
    """One row per point: counts, success rate with its Wilson 95 % interval, bands.

    Success means ``balanced`` (the run lasted its time without falling). Failed runs
    (an exception or a NaN state) are counted in ``n_failed`` and left out of the rate:
    they say nothing about balancing. Each figure of :data:`SUMMARY_METRICS` is given as
    the median and the 10th and 90th percentiles over the point's completed runs
    (linear interpolation; NaN entries, such as the time to fall of balanced runs, are
    skipped).
    """
    varied = [n for n in spec.varied]
    out: Table = {k: [] for k in ("point_id", "label", *varied, "n_runs", "n_failed",
                                  "n_balanced", "success_rate", "success_ci_low",
                                  "success_ci_high")}
    for m in SUMMARY_METRICS:
        for suffix in ("median", "p10", "p90"):
            out[f"{m}_{suffix}"] = []
    point_ids = np.asarray(table["point_id"])
    status = np.asarray(table["status"])
    for p in spec.points:
        idx = np.flatnonzero(point_ids == p.point_id)
        ok = idx[status[idx] == "ok"]
        bal = int(np.sum(np.asarray(table["balanced"])[ok] == 1.0)) if len(ok) else 0
        out["point_id"].append(p.point_id)
        out["label"].append(p.label)
        for n in varied:
            out[n].append(p.values[n] if n in p.values else p.settings.get(n))
        out["n_runs"].append(len(idx))
        out["n_failed"].append(len(idx) - len(ok))
        out["n_balanced"].append(bal)
        out["success_rate"].append(bal / len(ok) if len(ok) else math.nan)
        lo, hi = wilson_interval(bal, len(ok))
        out["success_ci_low"].append(lo)
        out["success_ci_high"].append(hi)
        for m in SUMMARY_METRICS:
            vals = np.asarray(table[m], dtype=float)[ok]
            vals = vals[np.isfinite(vals)]
            q = np.percentile(vals, [50, 10, 90]) if len(vals) else [math.nan] * 3
            for suffix, v in zip(("median", "p10", "p90"), q, strict=True):
                out[f"{m}_{suffix}"].append(float(v))
    return out


def write_table(table: Table, path: Path) -> Path:
    """Write ``table`` to ``path`` (``.parquet`` or ``.csv``, by suffix) and return it."""
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.Table.from_pydict(table), path)
        return path
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        names = list(table)
        w.writerow(names)
        for row in zip(*(table[n] for n in names), strict=True):
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])
    return path


def read_table(path: Path) -> Table:
    """Read a table written by :func:`write_table` (CSV values come back as strings
    unless they parse as numbers)."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pydict()
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    names, body = rows[0], rows[1:]
    return {n: [_number(r[i]) for r in body] for i, n in enumerate(names)}


def _number(s: str) -> Any:
    for kind in (int, float):
        try:
            return kind(s)
        except ValueError:
            pass
    return s


def have_parquet() -> bool:
    """Whether pyarrow is importable."""
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True
