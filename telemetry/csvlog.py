"""Plain-text (printf CSV) logs: a header line plus a TOML column map into the run log.

Many firmwares print one CSV line per control step. A column map says which printed column
fills which run-log column and in which unit it was printed::

    [csv]
    delimiter = ","           # default ","
    comment = "#"             # lines starting with it are skipped (default "#")
    ignore = ["loop_ms"]      # printed columns deliberately not imported

    [columns]
    time_ms  = { to = "t_us", unit = "ms" }
    roll_deg = { to = "est_roll", unit = "deg" }
    gx       = { to = "imu_gx", unit = "count" }
    rpm_w    = { to = "est_wheel_speed", unit = "rpm" }
    vbat_mv  = { to = "battery_v", unit = "mV" }
    pwm_rw   = { to = "duty_rw", unit = "-", scale = 0.001 }   # printed as per mille

A value becomes ``raw * scale * factor(unit -> run-log unit)``; integer columns are rounded.
Map mistakes (unknown run-log column, a unit that does not fit the column, a mapped column
missing from the header, a printed column neither mapped nor ignored) raise
:class:`CsvMapError` with one clear line. Bad data lines are counted with their line
numbers, never fatal. Without a ``seq`` column, seq is the data line's index.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from telemetry.decoder import FIRST_OFFSETS, Tally
from twin import runlog
from twin.tomlfile import read_toml

UNITS: dict[str, dict[str, float]] = {
    "us": {"us": 1.0, "ms": 1e3, "s": 1e6},
    "rad": {"rad": 1.0, "deg": math.pi / 180.0, "mrad": 1e-3},
    "rad/s": {"rad/s": 1.0, "deg/s": math.pi / 180.0, "rpm": 2.0 * math.pi / 60.0},
    "count": {"count": 1.0, "counts": 1.0},
    "V": {"V": 1.0, "mV": 1e-3},
    "-": {"-": 1.0, "%": 0.01},
    "N m": {"N m": 1.0, "Nm": 1.0, "mN m": 1e-3},
}
"""For each run-log unit, the printed units accepted and their factor to it."""

_COLUMN = {c.name: c for c in runlog.COLUMNS}


class CsvMapError(ValueError):
    """A column map that is invalid or does not fit the CSV's header line."""


@dataclass(frozen=True)
class MappedColumn:
    source: str
    target: str
    unit: str
    factor: float
    """raw value times factor = run-log value"""


@dataclass(frozen=True)
class ColumnMap:
    columns: tuple[MappedColumn, ...]
    delimiter: str = ","
    comment: str = "#"
    ignore: frozenset[str] = frozenset()


def parse_column_map(doc: Mapping[str, Any], where: str = "column map") -> ColumnMap:
    """A :class:`ColumnMap` from a parsed TOML document."""
    csv_opts = doc.get("csv", {})
    cols = doc.get("columns")
    if not isinstance(cols, Mapping) or not cols:
        raise CsvMapError(f"{where}: needs a [columns] table")
    out: list[MappedColumn] = []
    targets: dict[str, str] = {}
    for source, spec in cols.items():
        if not isinstance(spec, Mapping) or "to" not in spec or "unit" not in spec:
            raise CsvMapError(f"{where}: column {source!r} needs 'to' and 'unit'")
        target, unit = str(spec["to"]), str(spec["unit"])
        col = _COLUMN.get(target)
        if col is None:
            raise CsvMapError(f"{where}: column {source!r}: {target!r} is not a run-log column")
        accepted = UNITS.get(col.unit, {})
        if unit not in accepted:
            raise CsvMapError(
                f"{where}: column {source!r} -> {target}: unit {unit!r} does not fit "
                f"{col.unit!r} (use one of {', '.join(accepted)})"
            )
        if target in targets:
            raise CsvMapError(f"{where}: {target} mapped twice ({targets[target]!r}, {source!r})")
        targets[target] = source
        scale = spec.get("scale", 1.0)
        if not isinstance(scale, int | float) or not math.isfinite(scale):
            raise CsvMapError(f"{where}: column {source!r}: scale must be a finite number")
        out.append(MappedColumn(source, target, unit, float(scale) * accepted[unit]))
    return ColumnMap(
        tuple(out),
        delimiter=str(csv_opts.get("delimiter", ",")),
        comment=str(csv_opts.get("comment", "#")),
        ignore=frozenset(csv_opts.get("ignore", ())),
    )


def load_column_map(path: str | Path) -> ColumnMap:
    """Read a TOML column map file."""
    path = Path(path)
    doc = read_toml(path, "column map", CsvMapError)
    return parse_column_map(doc, str(path))


@dataclass
class CsvStats:
    lines: int = 0
    rows: int = 0
    bad_lines: Tally = field(default_factory=Tally)
    bad_values: Tally = field(default_factory=Tally)
    time_backwards: Tally = field(default_factory=Tally)
    duration_s: float = 0.0
    """``bad_lines`` offsets are 1-based line numbers; ``bad_values`` (a non-finite value
    for an integer column, stored as 0) and ``time_backwards`` offsets are row indices."""

    def measure(self, rows: np.ndarray) -> None:
        """Fill the time statistics from the table."""
        t = rows["t_us"]
        self.duration_s = float(np.ptp(t)) * 1e-6 if len(t) > 1 else 0.0
        back = np.flatnonzero(np.diff(t) < 0) + 1
        self.time_backwards = Tally(len(back), [int(k) for k in back[:FIRST_OFFSETS]])

    def to_json(self) -> dict[str, Any]:
        return {
            "lines": self.lines,
            "frames": self.rows,
            "duration_s": self.duration_s,
            "bad_lines": {"count": self.bad_lines.count,
                          "first_lines": self.bad_lines.first_offsets},
            "bad_values": {"count": self.bad_values.count,
                           "first_rows": self.bad_values.first_offsets},
            "time_backwards": self.time_backwards.count,
        }


def read_csv_log(lines: Iterable[str], cmap: ColumnMap, where: str = "CSV") -> tuple[
    np.ndarray, CsvStats
]:
    """Parse printf-CSV text lines into a run-log table.

    Raises
    ------
    CsvMapError
        No header line, or the header does not fit the map.
    """
    stats = CsvStats()
    it = iter(lines)
    header: list[str] | None = None
    for line in it:
        stats.lines += 1
        text = line.strip()
        if text and not text.startswith(cmap.comment):
            header = [h.strip() for h in text.split(cmap.delimiter)]
            break
    if header is None:
        raise CsvMapError(f"{where}: no header line")
    missing = [c.source for c in cmap.columns if c.source not in header]
    if missing:
        raise CsvMapError(
            f"{where}: header lacks mapped column(s) {', '.join(missing)} "
            f"(header: {', '.join(header)})"
        )
    mapped = {c.source for c in cmap.columns}
    extra = [h for h in header if h not in mapped and h not in cmap.ignore]
    if extra:
        raise CsvMapError(
            f"{where}: column(s) {', '.join(extra)} neither mapped nor in [csv] ignore"
        )
    index = [header.index(c.source) for c in cmap.columns]
    width = len(header)
    values: list[list[float]] = []
    for line in it:
        stats.lines += 1
        text = line.strip()
        if not text or text.startswith(cmap.comment):
            continue
        fields = text.split(cmap.delimiter)
        try:
            if len(fields) != width:
                raise ValueError
            values.append([float(fields[i]) for i in index])
        except ValueError:
            stats.bad_lines.add(stats.lines)
    rows = runlog.empty(len(values))
    stats.rows = len(values)
    table = np.array(values, dtype=float).reshape(len(values), len(index))
    for j, c in enumerate(cmap.columns):
        v = table[:, j] * c.factor
        if _COLUMN[c.target].dtype.startswith("i"):
            bad = ~np.isfinite(v)
            if bad.any():
                for k in np.flatnonzero(bad):
                    stats.bad_values.add(int(k))
                v = np.where(bad, 0, v)
            v = np.rint(v)
        rows[c.target] = v
    if "seq" not in {c.target for c in cmap.columns}:
        rows["seq"] = np.arange(len(rows))
    stats.measure(rows)
    return rows, stats
