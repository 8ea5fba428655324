"""Write run-log tables chunk by chunk as CSV or Parquet (chosen by file extension).

The table goes to ``OUT.partial`` and is renamed to ``OUT`` only when complete, so a
failed decode never leaves a file that looks finished.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from twin import runlog

FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


class OutputError(ValueError):
    """An output path that cannot be written in a known format."""


def format_of(path: str | Path) -> str:
    """``"csv"`` or ``"parquet"`` from the extension of ``path``."""
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise OutputError(f"{path}: unknown output format (use .csv or .parquet)")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise OutputError(
                "Parquet output needs pyarrow: pip install 'unicycle-twin[parquet]'"
            ) from None
    return fmt


class TableWriter:
    """Append run-log row chunks to a CSV or Parquet file; :meth:`close` publishes it."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.format = format_of(self.path)
        self.rows = 0
        self._tmp = self.path.with_name(self.path.name + ".partial")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._csv: TextIO | None = None
        self._pq: Any = None
        if self.format == "csv":
            self._csv = self._tmp.open("w", encoding="utf-8", newline="")
            self._csv.write(",".join(runlog.COLUMN_NAMES) + "\n")
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            schema = pa.schema([(c.name, pa.from_numpy_dtype(np.dtype(c.dtype)))
                                for c in runlog.COLUMNS])
            self._pq = pq.ParquetWriter(self._tmp, schema)

    def write(self, rows: np.ndarray) -> None:
        """Append a chunk of run-log rows."""
        if not len(rows):
            return
        self.rows += len(rows)
        if self._csv is not None:
            text = runlog.to_csv_text(rows)
            self._csv.write(text[text.index("\n") + 1 :])
        else:
            import pyarrow as pa

            table = pa.table({n: rows[n] for n in runlog.COLUMN_NAMES})
            self._pq.write_table(table)

    def close(self) -> None:
        """Finish the file and move it into place."""
        if self._csv is not None:
            self._csv.close()
        if self._pq is not None:
            self._pq.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Drop the unfinished output."""
        if self._csv is not None:
            self._csv.close()
        if self._pq is not None:
            self._pq.close()
        self._tmp.unlink(missing_ok=True)


def read_parquet(path: str | Path) -> np.ndarray:
    """Read a run-log Parquet file back into a ``twin.runlog.DTYPE`` table."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    rows = runlog.empty(table.num_rows)
    for name in runlog.COLUMN_NAMES:
        rows[name] = table.column(name).to_numpy()
    return rows
