"""Run a whole study: skip what the journal already has, run the rest, write the tables.

Outputs in ``out``:

=================  ==========================================================
``journal.jsonl``  one JSON record per finished run (the resumable state)
``study.json``     the spec's name and digest
``spec.toml``      a copy of the spec, when it came from a file
``runs.parquet``   one row per run (``runs.csv`` without pyarrow)
``summary.csv``    one row per point: success rate and Wilson interval, bands
``timing.csv``     wall time and worker of each run (kept out of the run table)
``plots/*.png``    the default plots (:mod:`twin.study.plots`)
=================  ==========================================================
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from twin.study.backends import Backend, InlineBackend
from twin.study.journal import JOURNAL, Journal, open_study, read_journal
from twin.study.spec import Spec
from twin.study.tables import (
    have_parquet,
    runs_table,
    summary_table,
    timing_table,
    write_table,
)


class ProgressSink(Protocol):
    """What :func:`run_study` reports progress to (:class:`twin.study.progress.StudyProgress`)."""

    def start(self, total: int, done: int = 0) -> None: ...
    def update(self, record: dict[str, Any]) -> None: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class StudyResult:
    """What a study did: ``runs`` in the table, ``failed`` among them, ``skipped`` (found
    in the journal on resume), ``seconds`` of wall time, and the files written."""

    runs: int
    failed: int
    skipped: int
    seconds: float
    table: Path
    summary: Path
    plots: list[Path] = field(default_factory=list)
    ignored_lines: int = 0

    def as_json(self) -> dict[str, Any]:
        """The ``--json`` contract: ``{"runs": N, "failed": M, "seconds": S}``."""
        return {"runs": self.runs, "failed": self.failed, "seconds": round(self.seconds, 3)}


def run_study(spec: Spec, out: str | Path, *, backend: Backend | None = None,
              resume: bool = False, progress: ProgressSink | None = None,
              plots: bool = True, table_format: str | None = None) -> StudyResult:
    """Run every run of ``spec`` not yet in ``out``'s journal and write the tables.

    Parameters
    ----------
    spec : Spec
        The parsed spec (:func:`twin.study.spec.load_spec`).
    out : path
        Output folder; created if missing.
    backend : Backend, optional
        Where runs execute; default this process.
    resume : bool
        Continue the study in ``out`` (skipping finished runs) instead of refusing to
        touch an existing one.
    progress : ProgressSink, optional
        Told the total, then every finished run.
    plots : bool
        Write the default plots (needs matplotlib).
    table_format : "parquet" | "csv", optional
        Default Parquet if pyarrow is installed, else CSV.

    Raises
    ------
    twin.study.journal.JournalError
        ``out`` holds a study and ``resume`` is false, or a different spec's study.
    """
    start = time.perf_counter()
    out = Path(out)
    backend = backend or InlineBackend()
    runs = spec.runs()
    open_study(out, spec.digest, spec.name, resume=resume)
    src = Path(spec.source)
    if src.is_file():
        shutil.copyfile(src, out / "spec.toml")
    journal_path = out / JOURNAL
    found, ignored = read_journal(journal_path) if resume else ({}, 0)
    keys = {r.run_id: r.key for r in runs}
    records = {i: rec for i, rec in found.items() if keys.get(i) == rec.get("key")}
    todo = [r for r in runs if r.run_id not in records]
    if progress:
        progress.start(len(runs), len(runs) - len(todo))
    try:
        with Journal(journal_path) as journal:
            for rec in backend.map(todo):
                journal.append(rec)
                records[int(rec["run_id"])] = rec
                if progress:
                    progress.update(rec)
    finally:
        if progress:
            progress.close()
    # build the tables from the journal as written, so fresh and resumed studies agree
    records, _ = read_journal(journal_path)
    table = runs_table(spec, runs, records)
    fmt = table_format or ("parquet" if have_parquet() else "csv")
    table_path = write_table(table, out / f"runs.{fmt}")
    summary = summary_table(spec, table)
    summary_path = write_table(summary, out / "summary.csv")
    write_table(timing_table({r.run_id: records[r.run_id] for r in runs}), out / "timing.csv")
    plot_paths: list[Path] = []
    if plots:
        from twin.study.plots import study_plots

        plot_paths = study_plots(spec, table, summary, out / "plots")
    failed = sum(s == "failed" for s in table["status"])
    return StudyResult(len(runs), failed, len(runs) - len(todo),
                       time.perf_counter() - start, table_path, summary_path, plot_paths,
                       ignored)
