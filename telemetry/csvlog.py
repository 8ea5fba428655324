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
    gy       = { to = "imu_gy", unit = "count", sign = -1 }     # axis mounted flipped
    enc      = { to = ["enc_rw", "enc_wheel"], unit = "count" } # one column, two targets

    [sensors]                 # the logging robot's sensor facts (twin.sensor_params)
    "encoders.rw_counts_per_rev" = 1000
    "imu.gyro_range_dps" = 250

    [calibration]             # the level calibration the firmware's estimator applies
    banner = 'gyro (?P<cal_gyro_x>\\S+) (?P<cal_gyro_y>\\S+) level (?P<cal_roll>\\S+)'
    cal_gyro_x = { unit = "count" }
    cal_gyro_y = { unit = "count", sign = -1 }
    cal_roll   = { unit = "deg" }
    cal_pitch  = { value = -0.097, unit = "deg" }   # or a literal value

A value becomes ``raw * sign * scale * factor(unit -> run-log unit)``; integer columns are
rounded. ``sign`` is +1 or -1 (an axis mounted or wired the other way round); ``to`` is
one run-log column or a list of them (each gets the same value). ``[sensors]`` holds
dotted names of the :mod:`twin.sensor_params` sections :data:`SENSOR_SECTIONS`, checked
by the parameters' own validation; replay and fit apply them to the twin's parameters.
A map of ``[sensors]`` alone gives those facts to a binary log.
``[calibration]`` gives the four level-calibration values of a binary header's
``cal_*`` keys (:data:`CALIBRATION_KEYS`) as literal values or as named groups of
a ``banner`` regular expression searched in the lines before the header (the firmware's
boot print, new at every boot): :class:`CalibrationSpec`; the values read are in
:attr:`CsvStats.calibration`, in printed units (converted to SI by
:func:`telemetry.replay.calibration.from_text`, which needs the gyro scale). A column's
``resolution`` is its print step in printed units (``0.001`` for ``%.3f``, ``1`` for an
integer): replay widens its parity gates by half of it (:attr:`ColumnMap.resolutions`).
The header line is the first line that holds every mapped column; lines before it (a
firmware's boot banner) are skipped and counted. ``key=value`` lines (``t=10 roll=-4.5``)
are read by key, without a header line. Map mistakes (unknown run-log column, a
unit that does not fit the column, no line holding every mapped column, a printed column
neither mapped nor ignored) raise :class:`CsvMapError` with one clear line. Bad data lines
are counted with their line numbers, never fatal. Without a ``seq`` column, seq is the data
row's index.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from telemetry.decoder import FIRST_OFFSETS, Tally
from telemetry.timing import timestamp_report
from telemetry.wire import CALIBRATION_KEYS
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

SENSOR_SECTIONS: tuple[str, ...] = ("imu", "encoders", "estimator")
"""Parameter sections a column map's ``[sensors]`` table may set: what the logging robot's
sensors and onboard estimator are (ranges, counts per revolution, mounting, precision)."""


CALIBRATION_UNITS: dict[str, tuple[str, ...]] = {
    "cal_roll": ("rad", "deg", "mrad"),
    "cal_pitch": ("rad", "deg", "mrad"),
    "cal_gyro_x": ("count", "counts", "rad/s", "deg/s"),
    "cal_gyro_y": ("count", "counts", "rad/s", "deg/s"),
}
"""Units a ``[calibration]`` key may be given in: level angles as angles, gyro zero-rate
offsets as angular rates (body frame) or as raw counts of the printed sensor axis."""


class CsvMapError(ValueError):
    """A column map that is invalid or does not fit the CSV's header line."""


@dataclass(frozen=True)
class CalibrationKey:
    """How one ``cal_*`` value is given: its unit, sign, and a literal value or None
    (then a named group of the banner pattern)."""

    unit: str
    sign: int = 1
    value: float | None = None


@dataclass(frozen=True)
class CalibrationSpec:
    """A column map's ``[calibration]``: the banner pattern (or None) and per key
    (:data:`CALIBRATION_KEYS`, all four) its unit, sign and literal value."""

    keys: dict[str, CalibrationKey]
    banner: re.Pattern[str] | None = None

    def literal(self) -> dict[str, float] | None:
        """The printed values when every key is literal, else None."""
        if any(k.value is None for k in self.keys.values()):
            return None
        return {name: float(k.value) for name, k in self.keys.items()}  # type: ignore[arg-type]

    def match(self, text: str) -> dict[str, float] | None:
        """The printed values from a banner line matching the pattern (literal values
        filled in), or None when it does not match or a group is not a number."""
        if self.banner is None:
            return None
        found = self.banner.search(text)
        if found is None:
            return None
        out: dict[str, float] = {}
        for name, key in self.keys.items():
            try:
                out[name] = float(key.value if key.value is not None else found.group(name))
            except (TypeError, ValueError):
                return None
        return out


def parse_calibration(table: Any, where: str = "column map") -> CalibrationSpec:
    """Validate a ``[calibration]`` table (module docstring).

    Raises
    ------
    CsvMapError
        A key missing or unknown, a unit that does not fit, a sign other than +-1, a
        banner that is not a regular expression or lacks a group for a non-literal key.
    """
    if not isinstance(table, Mapping):
        raise CsvMapError(f"{where}: [calibration] must be a table")
    unknown = sorted(set(table) - {"banner", *CALIBRATION_KEYS})
    if unknown:
        raise CsvMapError(f"{where}: [calibration]: unknown key(s) {', '.join(unknown)} "
                          f"(expected banner, {', '.join(CALIBRATION_KEYS)})")
    banner = None
    if "banner" in table:
        try:
            banner = re.compile(str(table["banner"]))
        except re.error as exc:
            raise CsvMapError(f"{where}: [calibration] banner: not a regular expression "
                              f"({exc})") from None
    keys: dict[str, CalibrationKey] = {}
    for name in CALIBRATION_KEYS:
        spec = table.get(name)
        if not isinstance(spec, Mapping) or "unit" not in spec:
            raise CsvMapError(f"{where}: [calibration] needs all of "
                              f"{', '.join(CALIBRATION_KEYS)}, each with a 'unit'; "
                              f"{name} is missing or has none")
        extra = sorted(set(spec) - {"unit", "sign", "value"})
        if extra:
            raise CsvMapError(f"{where}: [calibration] {name}: unknown key(s) "
                              f"{', '.join(extra)} (expected unit, sign, value)")
        unit = str(spec["unit"])
        if unit not in CALIBRATION_UNITS[name]:
            raise CsvMapError(f"{where}: [calibration] {name}: unit {unit!r} does not fit "
                              f"(use one of {', '.join(CALIBRATION_UNITS[name])})")
        sign = spec.get("sign", 1)
        if isinstance(sign, bool) or sign not in (1, -1):
            raise CsvMapError(f"{where}: [calibration] {name}: sign must be 1 or -1, "
                              f"got {sign!r}")
        value = spec.get("value")
        if value is not None and (isinstance(value, bool) or not isinstance(
                value, int | float) or not math.isfinite(value)):
            raise CsvMapError(f"{where}: [calibration] {name}: value must be a finite number")
        if value is None and (banner is None or name not in banner.groupindex):
            raise CsvMapError(f"{where}: [calibration] {name}: give a 'value' or a group "
                              f"(?P<{name}>...) in the banner pattern")
        keys[name] = CalibrationKey(unit, int(sign), None if value is None else float(value))
    return CalibrationSpec(keys, banner)


@dataclass(frozen=True)
class MappedColumn:
    source: str
    target: str
    unit: str
    factor: float
    """raw value times factor = run-log value (sign, scale and unit included)"""
    sign: int = 1
    resolution: float | None = None
    """The print step in printed units (``0.001`` for ``%.3f``), or None: not stated."""


@dataclass(frozen=True)
class ColumnMap:
    """A parsed column map: per printed column its run-log targets, and the robot's
    sensor facts.

    Attributes
    ----------
    columns
        One entry per (printed column, run-log column) pair.
    sensors
        ``[sensors]``: dotted sensor-parameter names and values, e.g.
        ``(("encoders.rw_counts_per_rev", 1000),)``, in file order.
    calibration
        ``[calibration]``: how the log gives its level calibration, or None.
    """

    columns: tuple[MappedColumn, ...]
    delimiter: str = ","
    comment: str = "#"
    ignore: frozenset[str] = frozenset()
    sensors: tuple[tuple[str, Any], ...] = ()
    calibration: CalibrationSpec | None = None

    @property
    def resolutions(self) -> dict[str, float]:
        """Run-log column -> its print step in run-log units, for the columns whose
        ``resolution`` the map states."""
        return {c.target: abs(c.factor) * c.resolution for c in self.columns
                if c.resolution is not None}

    @property
    def targets(self) -> tuple[str, ...]:
        """The run-log columns the map fills (``seq`` added when the map has none:
        :func:`read_csv_log` numbers the rows)."""
        names = tuple(dict.fromkeys(c.target for c in self.columns))
        return names if "seq" in names else (*names, "seq")

    @property
    def sensor_overrides(self) -> dict[str, Any]:
        """``[sensors]`` as a dict, for :meth:`twin.params.Params.replace`."""
        return dict(self.sensors)


def parse_sensors(table: Any, where: str = "column map") -> tuple[tuple[str, Any], ...]:
    """Validate a ``[sensors]`` table: dotted names of :data:`SENSOR_SECTIONS` fields,
    values checked by the parameters' own validation.

    Raises
    ------
    CsvMapError
        Not a table, a name outside those sections, or a value the parameter refuses.
    """
    from twin.params import ParameterError, Params

    if not isinstance(table, Mapping):
        raise CsvMapError(f"{where}: [sensors] must be a table of \"section.name\" = value")
    items = tuple((str(k), v) for k, v in table.items())
    base = Params()
    for name, value in items:
        section, _, field_name = name.partition(".")
        if section not in SENSOR_SECTIONS or not field_name:
            raise CsvMapError(f"{where}: [sensors] {name}: expected a name in "
                              f"{', '.join(s + '.*' for s in SENSOR_SECTIONS)}")
        try:
            base.replace({name: value})
        except ParameterError as exc:
            raise CsvMapError(f"{where}: [sensors] {exc}") from None
    return items


def parse_column_map(doc: Mapping[str, Any], where: str = "column map") -> ColumnMap:
    """A :class:`ColumnMap` from a parsed TOML document."""
    csv_opts = doc.get("csv", {})
    cols = doc.get("columns")
    if cols is None and ("sensors" in doc or "calibration" in doc):
        cols = {}  # sensor facts only, for a binary log (a CSV then has nothing mapped)
    elif not isinstance(cols, Mapping) or not cols:
        raise CsvMapError(f"{where}: needs a [columns] table")
    out: list[MappedColumn] = []
    targets: dict[str, str] = {}
    for source, spec in cols.items():
        if not isinstance(spec, Mapping) or "to" not in spec or "unit" not in spec:
            raise CsvMapError(f"{where}: column {source!r} needs 'to' and 'unit'")
        unknown = sorted(set(spec) - {"to", "unit", "scale", "sign", "resolution"})
        if unknown:
            raise CsvMapError(f"{where}: column {source!r}: unknown key(s) {', '.join(unknown)} "
                              "(expected to, unit, scale, sign, resolution)")
        to = spec["to"]
        names = [str(t) for t in to] if isinstance(to, list) else [str(to)]
        if not names:
            raise CsvMapError(f"{where}: column {source!r}: 'to' is an empty list")
        unit = str(spec["unit"])
        scale = spec.get("scale", 1.0)
        if isinstance(scale, bool) or not isinstance(scale, int | float) or not math.isfinite(
                scale):
            raise CsvMapError(f"{where}: column {source!r}: scale must be a finite number")
        sign = spec.get("sign", 1)
        if isinstance(sign, bool) or sign not in (1, -1):
            raise CsvMapError(f"{where}: column {source!r}: sign must be 1 or -1, got {sign!r}")
        resolution = spec.get("resolution")
        if resolution is not None and (isinstance(resolution, bool) or not isinstance(
                resolution, int | float) or not math.isfinite(resolution) or resolution <= 0):
            raise CsvMapError(f"{where}: column {source!r}: resolution must be a positive "
                              "number (the print step in printed units)")
        for target in names:
            col = _COLUMN.get(target)
            if col is None:
                raise CsvMapError(
                    f"{where}: column {source!r}: {target!r} is not a run-log column")
            accepted = UNITS.get(col.unit, {})
            if unit not in accepted:
                raise CsvMapError(
                    f"{where}: column {source!r} -> {target}: unit {unit!r} does not fit "
                    f"{col.unit!r} (use one of {', '.join(accepted)})"
                )
            if target in targets:
                raise CsvMapError(
                    f"{where}: {target} mapped twice ({targets[target]!r}, {source!r})")
            targets[target] = source
            out.append(MappedColumn(source, target, unit,
                                    int(sign) * float(scale) * accepted[unit], int(sign),
                                    None if resolution is None else float(resolution)))
    return ColumnMap(
        tuple(out),
        delimiter=str(csv_opts.get("delimiter", ",")),
        comment=str(csv_opts.get("comment", "#")),
        ignore=frozenset(csv_opts.get("ignore", ())),
        sensors=parse_sensors(doc.get("sensors", {}), where),
        calibration=(parse_calibration(doc["calibration"], where)
                     if "calibration" in doc else None),
    )


def load_column_map(path: str | Path) -> ColumnMap:
    """Read a TOML column map file."""
    path = Path(path)
    doc = read_toml(path, "column map", CsvMapError)
    return parse_column_map(doc, str(path))


_INT_LIMIT = 2.0**62
"""Largest magnitude an integer column takes from a text log; beyond it is a bad value."""


@dataclass
class CsvStats:
    """What a printf-CSV reader saw.

    ``bad_lines`` offsets are 1-based line numbers; ``bad_values`` (a non-finite value for
    an integer column, stored as 0) and ``time_backwards`` offsets are row indices.
    ``banner_lines`` counts the lines before the header line (a firmware's boot banner).
    ``calibration``: the map's ``[calibration]`` values in printed units (the first
    banner line its pattern matched, and the literal values), or None;
    ``calibration_line`` the 1-based number of the line they came from (0: literal).
    """

    lines: int = 0
    rows: int = 0
    banner_lines: int = 0
    bad_lines: Tally = field(default_factory=Tally)
    bad_values: Tally = field(default_factory=Tally)
    time_backwards: Tally = field(default_factory=Tally)
    duration_s: float = 0.0
    calibration: dict[str, float] | None = None
    calibration_line: int | None = None
    _t_min: int | None = field(default=None, repr=False)
    _t_max: int | None = field(default=None, repr=False)
    _t_last: int | None = field(default=None, repr=False)
    _times: list[np.ndarray] = field(default_factory=list, repr=False)
    """Every row's time, kept for the timestamp report (8 bytes per row)."""

    def measure(self, rows: np.ndarray) -> None:
        """Fill the time statistics from a whole table."""
        self._t_min = self._t_max = self._t_last = None
        self._times = []
        self.time_backwards = Tally()
        self.add_times(rows["t_us"], 0)

    def add_times(self, t_us: np.ndarray, row0: int) -> None:
        """Extend the time statistics by the times of rows ``row0, row0 + 1, ...`` [us]."""
        # a copy: a view of a table's column would keep the whole table alive
        t = np.array(t_us, dtype=np.int64, copy=True)
        if not len(t):
            return
        full = t if self._t_last is None else np.concatenate([[self._t_last], t])
        back = np.flatnonzero(np.diff(full) < 0) + row0 + (1 if self._t_last is None else 0)
        for k in back[:FIRST_OFFSETS]:
            self.time_backwards.add(int(k))
        self.time_backwards.count += max(0, len(back) - FIRST_OFFSETS)
        lo, hi = int(t.min()), int(t.max())
        self._t_min = lo if self._t_min is None else min(self._t_min, lo)
        self._t_max = hi if self._t_max is None else max(self._t_max, hi)
        self._t_last = int(t[-1])
        self.duration_s = (self._t_max - self._t_min) * 1e-6
        self._times.append(t)

    @property
    def timestamps(self) -> dict[str, Any]:
        """The rows' timestamp irregularities (:func:`telemetry.timing.timestamp_report`)."""
        t = np.concatenate(self._times) if self._times else np.zeros(0, dtype=np.int64)
        return timestamp_report(t).to_json()

    def to_json(self) -> dict[str, Any]:
        return {
            "lines": self.lines,
            "frames": self.rows,
            "banner_lines": self.banner_lines,
            "duration_s": self.duration_s,
            "bad_lines": {"count": self.bad_lines.count,
                          "first_lines": self.bad_lines.first_offsets},
            "bad_values": {"count": self.bad_values.count,
                           "first_rows": self.bad_values.first_offsets},
            "time_backwards": self.time_backwards.count,
            "time_backwards_rows": self.time_backwards.first_offsets,
            "timestamps": self.timestamps,
            "calibration": None if self.calibration is None else {
                "printed": {k: v if math.isfinite(v) else None  # JSON has no NaN
                            for k, v in self.calibration.items()},
                "line": self.calibration_line},
        }


def header_fields(text: str, cmap: ColumnMap) -> list[str]:
    """The stripped fields of a line split at the map's delimiter."""
    return [h.strip() for h in text.split(cmap.delimiter)]


def key_values(text: str, cmap: ColumnMap) -> dict[str, str] | None:
    """The fields of a ``key=value`` line, split at the map's delimiter (or at white space
    when the line holds no delimiter), or None if some field is not ``key=value``."""
    parts = text.split(cmap.delimiter) if cmap.delimiter in text else text.split()
    out: dict[str, str] = {}
    for part in parts:
        key, eq, value = part.partition("=")
        if not eq:
            return None
        out[key.strip()] = value.strip()
    return out


def header_kind(text: str, cmap: ColumnMap) -> str | None:
    """``"csv"`` for a header line holding every mapped column name, ``"kv"`` for a
    ``key=value`` line holding every mapped key, else None."""
    kv = key_values(text, cmap) if "=" in text else None
    names = set(kv) if kv is not None else set(header_fields(text, cmap))
    if all(c.source in names for c in cmap.columns):
        return "kv" if kv is not None else "csv"
    return None


def is_header(text: str, cmap: ColumnMap) -> bool:
    """Whether a line starts the data: a header line, or a first ``key=value`` line."""
    return header_kind(text, cmap) is not None


class CsvRows:
    """printf-CSV text lines to run-log rows, one line at a time, in bounded memory.

    Feed lines with :meth:`add`, take the rows converted so far with :meth:`take_rows`
    whenever convenient, and call :meth:`finish` at the end. The header line is the first
    line that holds every mapped column; lines before it (a firmware's boot banner) are
    counted as ``banner_lines`` and skipped. A firmware printing ``key=value`` lines
    (``t=120 roll=-4.5 ...`` or ``t=120,roll=-4.5,...``) needs no header: the first line
    holding every mapped key starts the data, and each line is read by key.

    Raises
    ------
    CsvMapError
        From :meth:`add`: the header line has a column neither mapped nor ignored. From
        :meth:`finish`: no line held every mapped column.
    """

    def __init__(self, cmap: ColumnMap, where: str = "CSV") -> None:
        self.cmap = cmap
        self.where = where
        self.stats = CsvStats()
        self._mode: str | None = None
        """None before the header, then ``"csv"`` or ``"kv"`` (key=value lines)."""
        self._index: list[int] = []
        self._width = 0
        self._pending: list[list[float]] = []
        self._likeliest: tuple[int, list[str]] | None = None
        """The banner line with the most fields (named if no header turns up)."""
        spec = cmap.calibration
        literal = spec.literal() if spec is not None else None
        if literal is not None and (spec is None or spec.banner is None):
            self.stats.calibration, self.stats.calibration_line = literal, 0

    @property
    def header_found(self) -> bool:
        return self._mode is not None

    def add(self, line: str) -> bool:
        """One line (its line ending is ignored); True if it became a data row."""
        self.stats.lines += 1
        text = line.strip()
        if not text or text.startswith(self.cmap.comment):
            return False
        if self._mode is None and not self._header(text):
            return False
        try:
            if self._mode == "kv":
                kv = key_values(text, self.cmap)
                if kv is None:
                    raise ValueError
                values = [float(kv[c.source]) for c in self.cmap.columns]
            else:
                fields = text.split(self.cmap.delimiter)
                if len(fields) != self._width:
                    raise ValueError
                values = [float(fields[i]) for i in self._index]
            self._pending.append(values)
        except (ValueError, KeyError):
            self.stats.bad_lines.add(self.stats.lines)
            return False
        return True

    def cut_line(self) -> None:
        """A line known to be incomplete (cut by a disconnect or the end of a recording):
        counted, and bad once the header was seen."""
        self.stats.lines += 1
        if self._mode is None:
            self.stats.banner_lines += 1
        else:
            self.stats.bad_lines.add(self.stats.lines)

    def _header(self, text: str) -> bool:
        """Look for the header in a line before it; True if the line is also data (the
        first ``key=value`` line)."""
        kind = header_kind(text, self.cmap)
        kv = key_values(text, self.cmap) if kind == "kv" else None
        fields = list(kv) if kv is not None else header_fields(text, self.cmap)
        if kind is None:
            self.stats.banner_lines += 1
            spec = self.cmap.calibration
            if spec is not None and self.stats.calibration is None:
                found = spec.match(text)
                if found is not None:
                    self.stats.calibration = found
                    self.stats.calibration_line = self.stats.lines
            if self._likeliest is None or len(fields) > len(self._likeliest[1]):
                self._likeliest = (self.stats.lines, fields)
            return False
        mapped = {c.source for c in self.cmap.columns}
        extra = [h for h in fields if h not in mapped and h not in self.cmap.ignore]
        if extra:
            raise CsvMapError(
                f"{self.where}: column(s) {', '.join(extra)} neither mapped nor in [csv] ignore"
            )
        self._mode = kind
        if kind == "csv":
            self._index = [fields.index(c.source) for c in self.cmap.columns]
            self._width = len(fields)
        return kind == "kv"

    def finish(self) -> None:
        """End of input: raises :class:`CsvMapError` if no header line was found."""
        if self._mode is not None:
            return
        if self._likeliest is None:
            raise CsvMapError(f"{self.where}: no header line")
        number, fields = self._likeliest
        missing = list(dict.fromkeys(c.source for c in self.cmap.columns
                                     if c.source not in fields))
        raise CsvMapError(
            f"{self.where}: no header line with every mapped column; line {number} "
            f"lacks mapped column(s) {', '.join(missing)} (it holds: {', '.join(fields)})"
        )

    def take_rows(self) -> np.ndarray:
        """The rows converted since the last call (``twin.runlog.DTYPE``)."""
        values, self._pending = self._pending, []
        n = len(values)
        row0 = self.stats.rows
        rows = runlog.empty(n)
        table = np.array(values, dtype=float).reshape(n, len(self.cmap.columns))
        for j, c in enumerate(self.cmap.columns):
            v = table[:, j] * c.factor
            if _COLUMN[c.target].dtype.startswith("i"):
                # non-finite, or beyond what the integer column holds (an int64)
                bad = ~(np.abs(v) < _INT_LIMIT)
                if bad.any():
                    for k in np.flatnonzero(bad):
                        self.stats.bad_values.add(row0 + int(k))
                    v = np.where(bad, 0, v)
                v = np.rint(v)
            rows[c.target] = v
        if "seq" not in {c.target for c in self.cmap.columns}:
            rows["seq"] = row0 + np.arange(n)
        self.stats.rows += n
        self.stats.add_times(rows["t_us"], row0)
        return rows


def read_csv_log(lines: Iterable[str], cmap: ColumnMap, where: str = "CSV") -> tuple[
    np.ndarray, CsvStats
]:
    """Parse printf-CSV text lines into a run-log table (all of it; :class:`CsvRows`
    converts in pieces).

    Raises
    ------
    CsvMapError
        No header line, or the header does not fit the map.
    """
    reader = CsvRows(cmap, where)
    for line in lines:
        reader.add(line)
    reader.finish()
    return reader.take_rows(), reader.stats
