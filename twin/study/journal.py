"""The study journal: one JSON line per finished run, appended as runs finish.

``DIR/journal.jsonl`` is the study's only state. A killed study leaves every finished
run in it (each line is written and flushed whole); ``--resume`` reads it back and
skips those runs. A last line cut short by the kill is not valid JSON and is ignored
(and counted), as are lines whose run key does not belong to the spec.

``DIR/study.json`` records the spec's digest so a resume with a changed spec is
refused rather than mixing two studies in one table.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any

JOURNAL = "journal.jsonl"
HEADER = "study.json"


class JournalError(ValueError):
    """The output folder holds another study, or a study where none was expected."""


def read_journal(path: Path) -> tuple[dict[int, dict[str, Any]], int]:
    """The records in a journal by run id (last one wins) and the count of bad lines."""
    records: dict[int, dict[str, Any]] = {}
    bad = 0
    if not path.exists():
        return records, bad
    with path.open(encoding="utf-8") as fh:
        for line in fh:
            try:
                rec = json.loads(line)
                records[int(rec["run_id"])] = rec
            except (ValueError, KeyError, TypeError):
                bad += 1
    return records, bad


class Journal:
    """Append-only writer of run records (a context manager)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh: IO[str] | None = None

    def __enter__(self) -> Journal:
        # a cut-short last line from a killed study must not swallow the next record
        if self.path.exists() and self.path.stat().st_size:
            with self.path.open("rb") as fh:
                fh.seek(-1, os.SEEK_END)
                needs_newline = fh.read(1) != b"\n"
        else:
            needs_newline = False
        self._fh = self.path.open("a", encoding="utf-8")
        if needs_newline:
            self._fh.write("\n")
        return self

    def append(self, record: dict[str, Any]) -> None:
        """Write one record as one line and flush it to the OS."""
        assert self._fh is not None, "use Journal as a context manager"
        self._fh.write(json.dumps(record, sort_keys=True) + "\n")
        self._fh.flush()

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def open_study(out: Path, digest: str, name: str, *, resume: bool) -> None:
    """Prepare ``out`` for a study with spec digest ``digest``.

    Raises
    ------
    JournalError
        ``out`` already holds a journal and ``resume`` is false (it would be lost), or it
        holds a different spec's study and ``resume`` is true.
    """
    out.mkdir(parents=True, exist_ok=True)
    header = out / HEADER
    journal = out / JOURNAL
    if journal.exists() and not resume:
        raise JournalError(f"{out} already holds a study; pass --resume to continue it "
                           "or choose another --out")
    if resume and header.exists():
        try:
            old = json.loads(header.read_text(encoding="utf-8")).get("digest")
        except ValueError:
            old = None
        if old != digest:
            raise JournalError(f"{out} holds a different study (spec digest {old}, this "
                               f"spec {digest}); choose another --out")
    header.write_text(json.dumps({"name": name, "digest": digest}) + "\n", encoding="utf-8")
