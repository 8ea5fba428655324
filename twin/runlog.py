"""The run-log schema: one row per control step, shared by the twin and the telemetry.

The twin writes its runs in this schema, and the telemetry decoder turns the robot's
frames into the same table, so every replay and comparison path can be tested on
twin-made logs and a twin run can be replayed like a field log.

State names follow the paper's state vector x = [θ̇r, φ, φ̇, θ̇w, ψ, ψ̇] (eq. 17) and run
unchanged from the URDF's joints to the log and the reports:

=============  ======  ==========================================================
name           symbol  meaning
=============  ======  ==========================================================
rw_speed       θ̇r      reaction wheel speed relative to the body [rad/s]
roll           φ       roll angle about the travel direction x [rad]
roll_rate      φ̇       roll rate [rad/s]
wheel_speed    θ̇w      travel wheel speed relative to the ground [rad/s]
pitch          ψ       pitch angle about the wheel axle y [rad]
pitch_rate     ψ̇       pitch rate [rad/s]
=============  ======  ==========================================================

Axes and signs (body x forward, y along the axle, z up; roll about x, pitch about y;
gyro and accelerometer in the body axes, ``imu_az`` = +1 g upright; encoders relative to
the body; positive duty, positive joint torque) are tabulated in
docs/telemetry-format.md, section 9.1.

Columns a source cannot know are NaN (the robot has no true state; the twin has no
loop-overrun counter unless it models one); integer columns the source lacks are 0.
"""

from __future__ import annotations

import csv
import io
import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

STATE_NAMES: tuple[str, ...] = (
    "rw_speed",
    "roll",
    "roll_rate",
    "wheel_speed",
    "pitch",
    "pitch_rate",
)
"""The paper's state order (eq. 17)."""

INPUT_NAMES: tuple[str, ...] = ("duty_rw", "duty_wheel")
"""Controller outputs: PWM duties in [-1, 1] of the reaction wheel and travel wheel motors."""

IMU_AXES: tuple[str, ...] = ("ax", "ay", "az", "gx", "gy", "gz")


@dataclass(frozen=True)
class Column:
    """One run-log column: name, numpy dtype, unit and meaning."""

    name: str
    dtype: str
    unit: str
    doc: str


def _state_columns(prefix: str, what: str) -> list[Column]:
    units = {"rw_speed": "rad/s", "roll": "rad", "roll_rate": "rad/s",
             "wheel_speed": "rad/s", "pitch": "rad", "pitch_rate": "rad/s"}
    return [Column(f"{prefix}_{s}", "f8", units[s], f"{what} {s}") for s in STATE_NAMES]


COLUMNS: tuple[Column, ...] = (
    Column("t_us", "i8", "us", "controller (MCU) time of the control step"),
    Column("seq", "i8", "-", "frame or control-step sequence number"),
    *_state_columns("true", "true"),
    *[Column(f"imu_{a}", "i4", "count", f"raw IMU {a} reading (int16 range)") for a in IMU_AXES],
    Column("enc_rw", "i8", "count", "reaction wheel encoder count (relative to the body)"),
    Column("enc_wheel", "i8", "count", "travel wheel encoder count (relative to the body)"),
    *_state_columns("est", "onboard estimate of"),
    Column("duty_rw", "f8", "-", "commanded reaction wheel duty in [-1, 1]"),
    Column("duty_wheel", "f8", "-", "commanded travel wheel duty in [-1, 1]"),
    Column("torque_rw", "f8", "N m", "reaction wheel motor torque at the gearbox shaft"),
    Column("torque_wheel", "f8", "N m", "travel wheel motor torque at the gearbox shaft"),
    Column("battery_v", "f8", "V", "battery (H-bridge supply) voltage"),
    Column("loop_overruns", "i8", "-", "cumulative control-loop overruns"),
    Column("tx_drops", "i8", "-", "cumulative telemetry frames the firmware dropped"),
)
"""Every run-log column, in file order."""

COLUMN_NAMES: tuple[str, ...] = tuple(c.name for c in COLUMNS)
DTYPE = np.dtype([(c.name, c.dtype) for c in COLUMNS])
"""Structured dtype of one run-log row."""


def empty(n: int) -> np.ndarray:
    """A run-log table of n rows: floats NaN, integers 0."""
    rows = np.zeros(n, dtype=DTYPE)
    for c in COLUMNS:
        if c.dtype.startswith("f"):
            rows[c.name] = np.nan
    return rows


_DEFAULTS: tuple[float | int, ...] = tuple(
    float("nan") if c.dtype.startswith("f") else 0 for c in COLUMNS
)
_INDEX = {c.name: i for i, c in enumerate(COLUMNS)}


def blank_values() -> list[float | int]:
    """Every column's value of an empty row, in file order: floats NaN, integers 0."""
    return list(_DEFAULTS)


def row_from_values(values: Sequence[float | int]) -> np.void:
    """One run-log row from all its column values in file order (:data:`COLUMNS`)."""
    return np.array([tuple(values)], dtype=DTYPE)[0]


def column_index(name: str) -> int:
    """Position of column ``name`` in a row.

    Raises
    ------
    KeyError
        ``name`` is not a run-log column.
    """
    return _INDEX[name]


def column_span(names: Sequence[str]) -> slice:
    """The slice of a row that holds the consecutive columns ``names``, in that order.

    Raises
    ------
    ValueError
        The columns are not consecutive in file order.
    """
    start = _INDEX[names[0]]
    if [_INDEX[n] for n in names] != list(range(start, start + len(names))):
        raise ValueError(f"columns {', '.join(names)} are not consecutive")
    return slice(start, start + len(names))


def states(rows: np.ndarray, prefix: str) -> np.ndarray:
    """The (n, 6) state matrix of a table, for prefix ``"true"`` or ``"est"``."""
    return np.column_stack([rows[f"{prefix}_{s}"] for s in STATE_NAMES])


def write_csv(rows: np.ndarray, path: str | Path) -> None:
    """Write a run-log table as CSV with a header line of column names.

    Floats use ``repr`` precision so a CSV round trip is exact. Written in batches of
    :data:`CSV_BATCH` rows, so the text of a long run is never held whole.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        fh.write(to_csv_text(rows[:CSV_BATCH]))
        for start in range(CSV_BATCH, len(rows), CSV_BATCH):
            fh.write(to_csv_text(rows[start:start + CSV_BATCH], header=False))


def to_csv_text(rows: np.ndarray, header: bool = True) -> str:
    """The CSV text of a run-log table (exact float round trip), with its header line
    unless ``header`` is False."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    names = rows.dtype.names or ()
    if header:
        writer.writerow(names)
    columns = [rows[n].tolist() for n in names]
    for values in zip(*columns, strict=True):
        writer.writerow([repr(v) if isinstance(v, float) else v for v in values])
    return buf.getvalue()


CSV_BATCH = 8192
"""Rows written or parsed per batch by :func:`write_csv` and :func:`iter_csv` [rows]
(about 2 MB of text at a time)."""

MAX_CSV_FIELD = 1 << 10
"""Longest field of a run-log CSV [characters]: a number is never longer."""


def read_csv(path: str | Path) -> np.ndarray:
    """Read a run-log CSV written by :func:`write_csv` into a structured array.

    Raises
    ------
    ValueError
        A column is missing, a value does not parse or is out of its column's range.
    """
    parts = list(iter_csv(path))
    return np.concatenate(parts) if parts else empty(0)


def iter_csv(path: str | Path, batch: int = CSV_BATCH) -> Iterator[np.ndarray]:
    """The rows of a run-log CSV in tables of at most ``batch`` rows, so memory stays flat
    in the file's length.

    Raises
    ------
    ValueError
        As :func:`read_csv`, naming the line.
    """
    path = Path(path)
    with path.open(newline="", encoding="utf-8", errors="replace") as fh:
        reader = csv.reader(_bounded_lines(fh, path))
        try:
            header = next(reader, None)
            if header is None:
                raise ValueError(f"{path}: empty file")
            missing = [n for n in COLUMN_NAMES if n not in header]
            if missing:
                raise ValueError(f"{path}: not a run log, missing columns {', '.join(missing)}")
            index = [header.index(n) for n in COLUMN_NAMES]
            while True:
                records = list(itertools.islice(reader, batch))
                if not records:
                    return
                yield _table(records, index, path, reader.line_num - len(records) + 1)
        except csv.Error as exc:
            raise ValueError(f"{path}: line {reader.line_num}: {exc}") from None


def _bounded_lines(fh: TextIO, path: Path) -> Iterator[str]:
    """The file's lines, refusing one longer than a row of numbers can be (a line with a
    huge field is not a run log; it is never read whole)."""
    longest = (len(COLUMNS) + 1) * MAX_CSV_FIELD
    for n in itertools.count(1):
        line = fh.readline(longest + 1)
        if not line:
            return
        if len(line) > longest:
            raise ValueError(f"{path}: line {n}: longer than {longest} characters, not a "
                             "run-log row")
        yield line


def _table(records: list[list[str]], index: list[int], path: Path, line0: int) -> np.ndarray:
    rows = empty(len(records))
    for c, i in zip(COLUMNS, index, strict=True):
        cast = int if c.dtype.startswith("i") else float
        try:
            rows[c.name] = [cast(r[i]) for r in records]
        except (ValueError, IndexError) as exc:
            raise ValueError(f"{path}: column {c.name} (lines {line0}-"
                             f"{line0 + len(records) - 1}): {exc}") from None
        except OverflowError:
            raise ValueError(f"{path}: column {c.name} (lines {line0}-"
                             f"{line0 + len(records) - 1}): a value is out of the range of "
                             f"{np.dtype(c.dtype)}") from None
    return rows
