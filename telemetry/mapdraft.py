"""Draft the column map a firmware's printf-CSV log needs, from the log itself.

``telemetry columns LOG`` (and :func:`draft_column_map`) reads a log, finds its header
line and writes a column map (:mod:`telemetry.csvlog`, docs/telemetry-format.md
section 9) to start from. Every mapped column carries the reason for its guess in a
trailing comment; columns it cannot place are commented out and listed in
``[csv] ignore``, so the draft is a valid map as written. What no log tells, the
draft says it does not know: signs (section 9.1), encoder resolution and IMU full
scales (``[sensors]``, written commented out). ``telemetry replay`` with the draft then
names the signs and scales the log's own signals disagree on (its consistency line).

**Header line**: the first line of at least two fields, none of them a number, whose
next data line has as many fields, all numbers, split at one of :data:`DELIMITERS`.
Lines before it (the firmware's boot banner) are kept as comments; the first one
holding numbers (one with a calibration word first: :data:`_CAL_WORDS`) is offered as a
commented ``[calibration] banner`` pattern.

**From the name** (:data:`NAME_RULES`, matched on the lower-cased name without
separators, after a unit suffix of :data:`NAME_UNITS` such as ``_deg``, ``_mv`` or
``[ms]`` is taken off):

=================================== ==================== =====================
names                               run-log column       unit without a suffix
=================================== ==================== =====================
``ms millis`` / ``us micros``       ``t_us``             ms / us
``t time timestamp ts``             ``t_us``             from the data
``seq seqno sample frame``          ``seq``              ``-``
``roll phi``, ``pitch psi``         ``est_roll/pitch``   from the data
``gx gyro_x gyrx`` (y, z)           ``imu_gx`` ...       count
``ax acc_x accel_x`` (y, z)         ``imu_ax`` ...       count
``enc_r enc_rw encoder_r`` ...      ``enc_rw``           count
``enc_w enc_wheel encoder_w`` ...   ``enc_wheel``        count
``pwm_r duty_rw u_r`` ...           ``duty_rw``          from the data
``pwm_w duty_wheel u_w`` ...        ``duty_wheel``       from the data
``rpm_r speed_rw`` / ``rpm_w`` ...  ``est_rw_speed`` ... rpm with ``rpm``
``roll_rate`` / ``pitch_rate``      ``est_*_rate``       from the name only
``vbat battery batt vin``           ``battery_v``        from the data
=================================== ==================== =====================

**From the data** (the first :data:`MAX_ROWS` data rows):

* time: the unit (s, ms, us) that makes the median step the twin's control period
  (``timing.control_dt_us``, 10 ms): a step of ~10 is ms, ~10000 us. Without a time
  name, a first column that only grows is taken as time that way.
* angles: ``|max| > pi/2`` is degrees (a fallen robot lies at 90 deg, pi/2 in rad);
  otherwise, with a gyro mapped, the scale ratio of the angle's change to the
  integrated gyro rate (the replay's consistency check,
  :func:`telemetry.replay.consistency.gyro_angle_ratio`, at the twin's default gyro
  full scale): 1 in rad, 180/pi in deg, each within :data:`GYRO_WINDOW`; otherwise
  rad, marked to check.
* PWM: integers of ``|max| <= 2^b - 1`` (the smallest such b from 8) are a b-bit
  compare value, ``scale = 1/(2^b - 1)``, ``resolution = 1``; numbers within 1 a
  duty, within 100 per cent.
* battery: mV or V, whichever puts the median nearer the motor supply voltage
  (``motor_rw.supply_voltage``).
* ``resolution``: a column printed with the same number of decimals on every row
  (``%.3f``) gets that print step.
* gyro and accelerometer columns must be integer counts (a name in deg/s or g becomes
  counts through ``scale``, at the twin's default full scale).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from telemetry import textlog
from telemetry.journal import MAGIC, JournalError, is_journal
from telemetry.sources import SNIFF, InputError, existing_log

if TYPE_CHECKING:
    from twin.params import Params

DELIMITERS: tuple[str, ...] = (",", ";", "\t")
"""Field delimiters tried, in this order, on each line before the header."""
MAX_ROWS = 100_000
"""Data rows the guesses look at (1000 s at 100 Hz) [rows]."""
BANNER_SHOWN = 20
"""Banner lines copied into the draft as comments (the rest are counted)."""
BANNER_KEPT = 200
"""Banner lines searched for sensor facts and a calibration line (the rest are counted)."""
COMMENT = "#"
"""Lines starting with it are comments, as csvlog's default ``[csv] comment``."""
GYRO_WINDOW = 4.0
"""How far (a factor, either way) an angle's ratio to the integrated gyro may be from 1
(rad) or 180/pi (deg) and still decide the unit: wide enough for a gyro full scale off by
2 on top of the estimate's own deviation (1.06-1.11 on correct logs,
:mod:`telemetry.replay.consistency`), narrow enough to keep the two apart
(57.3 / 4^2 > 1)."""

NAME_UNITS: dict[str, str] = {
    "ms": "ms", "us": "us", "s": "s", "sec": "s",
    "deg": "deg", "rad": "rad", "mrad": "mrad",
    "dps": "deg/s", "degs": "deg/s", "deg/s": "deg/s", "deg_s": "deg/s",
    "rads": "rad/s", "rad/s": "rad/s", "rad_s": "rad/s", "rpm": "rpm",
    "mv": "mV", "v": "V", "pct": "%", "percent": "%", "%": "%", "g": "g",
}
"""A name's unit suffix (``roll_deg``, ``vbat[mV]``, ``gx (dps)``) -> the printed unit."""

NAME_RULES: tuple[tuple[str, str, str | None], ...] = (
    (r"ms|millis|tms|timems", "t_us", "ms"),
    (r"us|micros|tus|timeus", "t_us", "us"),
    (r"t|time|timestamp|ts", "t_us", None),
    (r"seq|seqno|sample|frame", "seq", "-"),
    (r"(est)?(roll|phi)(est)?", "est_roll", None),
    (r"(est)?(pitch|psi)(est)?", "est_pitch", None),
    (r"(est)?(roll|phi)(rate|dot)|droll|dphi", "est_roll_rate", None),
    (r"(est)?(pitch|psi)(rate|dot)|dpitch|dpsi", "est_pitch_rate", None),
    (r"(g|gyro|gyr|imug)(?P<axis>[xyz])", "imu_g{axis}", "count"),
    (r"(a|acc|accel|imua)(?P<axis>[xyz])", "imu_a{axis}", "count"),
    (r"(enc|encoder|ticks)(r|rw|reaction)|(rw|reaction)(enc|encoder|ticks)", "enc_rw",
     "count"),
    (r"(enc|encoder|ticks)(w|wh|whl|wheel|drive)|(wheel|whl|drive)(enc|encoder|ticks)",
     "enc_wheel", "count"),
    (r"(pwm|duty|u)(r|rw|reaction)|(rw|reaction)(pwm|duty)", "duty_rw", None),
    (r"(pwm|duty|u)(w|wh|whl|wheel|drive)|(wheel|whl|drive)(pwm|duty)", "duty_wheel", None),
    (r"(rpm|speed|vel|omega)(r|rw|reaction)|(rw|reaction)(rpm|speed|vel)", "est_rw_speed",
     None),
    (r"(rpm|speed|vel|omega)(w|wh|whl|wheel)|(wheel|whl)(rpm|speed|vel)", "est_wheel_speed",
     None),
    (r"v?bat|v?batt|battery|vbattery|vin|vbus|vsupply", "battery_v", None),
)
"""(regular expression on the bare name, run-log column, unit it implies or None)."""

AMBIGUOUS: tuple[tuple[str, str, str], ...] = (
    (r"enc|encoder|ticks", "encoder of which motor? enc_rw or enc_wheel",
     '{ to = "enc_rw", unit = "count" }'),
    (r"pwm|duty|u", "duty of which motor? duty_rw or duty_wheel",
     '{ to = "duty_rw", unit = "-" }'),
    (r"rpm|speed", "speed of which wheel? est_rw_speed or est_wheel_speed",
     '{ to = "est_rw_speed", unit = "rpm" }'),
)
"""Names the table knows the kind of, not the motor: (pattern, why, the map entry
offered to start from), written commented out."""
CALIBRATION_ORDER: tuple[str, ...] = ("cal_gyro_x", "cal_gyro_y", "cal_roll", "cal_pitch")
"""The order a banner's numbers are guessed to give the level calibration's keys
(:data:`telemetry.wire.CALIBRATION_KEYS`): the gyro offsets, then the level."""

_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_CAL_WORDS = re.compile(r"cal|off|bias|level|zero", re.I)


@dataclass(frozen=True)
class ColumnGuess:
    """One printed column: where the draft maps it (``target`` None: not placed) and why."""

    name: str
    target: str | None
    unit: str | None = None
    scale: float | None = None
    resolution: float | None = None
    reason: str = ""
    hint: str | None = None
    """For a column not placed: the ``{ to = ..., unit = ... }`` to start from, if any."""


@dataclass(frozen=True)
class ColumnMapDraft:
    """A drafted column map: what was found and guessed; :meth:`to_toml` writes it.

    ``banner`` holds the first lines before the header as (line number, text)
    (``banner_lines`` counts them all),
    ``rows`` the data rows the guesses looked at, ``sensors`` the ``[sensors]`` keys
    offered commented out as (name, value, why), ``calibration`` a suggested
    ``[calibration]`` banner pattern as (line number, pattern, keys in group order).
    """

    path: str
    header_line: int
    delimiter: str
    columns: tuple[ColumnGuess, ...]
    rows: int
    banner: tuple[tuple[int, str], ...] = ()
    banner_lines: int = 0
    sensors: tuple[tuple[str, int, str], ...] = ()
    calibration: tuple[int, str, tuple[str, ...]] | None = None
    trailing_delimiter: bool = False
    """The header line ends with the delimiter: the empty column after it is ignored."""

    @property
    def ignored(self) -> list[str]:
        """``[csv] ignore``: the columns not placed (and ``""`` after a trailing
        delimiter)."""
        return [c.name for c in self.columns if c.target is None] + (
            [""] if self.trailing_delimiter else [])

    def to_toml(self) -> str:
        """The draft as a column map file (valid as written; module docstring)."""
        return _render(self)


# --- reading -------------------------------------------------------------------------

def _chunks(path: Path) -> Iterator[bytes]:
    """The file's bytes, or a recorder journal's data payloads."""
    with path.open("rb") as fh:
        if is_journal(fh.read(len(MAGIC))):
            fh.seek(0)
            yield from textlog.journal_data(fh)
            return
        fh.seek(0)
        yield from iter(lambda: fh.read(SNIFF), b"")


def _lines(chunks: Iterable[bytes]) -> Iterator[str]:
    """The stripped text lines of a byte stream; a line longer than
    :data:`telemetry.textlog.MAX_LINE` bytes comes out blank (held in memory up to that)."""
    partial, overlong = b"", False
    for chunk in chunks:
        *complete, partial = (partial + chunk).split(b"\n")
        for raw in complete:
            yield "" if overlong else raw.decode("utf-8", errors="replace").strip()
            overlong = False
        if len(partial) > textlog.MAX_LINE:
            partial, overlong = b"", True
    if partial.strip() and not overlong:
        yield partial.decode("utf-8", errors="replace").strip()


def _is_number(text: str) -> bool:
    return _NUMBER.fullmatch(text) is not None


def _split(line: str, delimiter: str) -> list[str]:
    fields = [f.strip() for f in line.split(delimiter)]
    while len(fields) > 1 and fields[-1] == "":  # a trailing delimiter
        fields.pop()
    return fields


def _names(line: str) -> tuple[str, list[str]] | None:
    """(delimiter, names) if the line could be a header line."""
    for d in DELIMITERS:
        fields = _split(line, d)
        if len(fields) >= 2 and all(f and not _is_number(f) for f in fields):
            return d, fields
    return None


@dataclass
class _Column:
    """A column's printed values as read: numbers, and how they were printed."""

    values: np.ndarray
    integer: bool
    """Every value printed without a decimal point or exponent."""
    decimals: int | None
    """The number of decimals when every value had the same (``%.3f``: 3), else None."""

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.values))) if len(self.values) else math.nan


@dataclass
class _Banner:
    """The lines before the header: the first :data:`BANNER_KEPT` as (line number,
    text), and how many there were."""

    kept: list[tuple[int, str]]
    count: int = 0

    def append(self, line: tuple[int, str]) -> None:
        self.count += 1
        if len(self.kept) < BANNER_KEPT:
            self.kept.append(line)


def _read(path: Path) -> tuple[int, str, list[str], _Banner, dict[str, _Column], bool]:
    """(header line number, delimiter, names, banner, columns, whether the header line
    ends with the delimiter)."""
    lines = _lines(_chunks(path))
    banner = _Banner([])
    candidate: tuple[int, str, str, list[str]] | None = None  # number, text, delimiter, names
    number = 0
    for line in lines:
        number += 1
        if not line or line.startswith(COMMENT):
            if line:
                banner.append((number, line))
            continue
        if candidate is not None:
            fields = _split(line, candidate[2])
            if len(fields) == len(candidate[3]) and all(_is_number(f) for f in fields):
                break
            banner.append((candidate[0], candidate[1]))
            candidate = None
        found = _names(line)
        if found is not None:
            candidate = (number, line, *found)
            continue
        banner.append((number, line))
    else:
        raise InputError(f"{path}: no header line (a line of column names followed by "
                         "lines of numbers): a draft needs the printed column names")
    header_line, header, delimiter, names = candidate
    rows: list[list[float]] = []
    integer = [True] * len(names)
    decimals: list[set[int]] = [set() for _ in names]

    def take(text: str) -> None:
        fields = _split(text, delimiter)
        if len(fields) != len(names) or not all(_is_number(f) for f in fields):
            return  # a bad line (cut, garbled): csvlog counts it, the draft skips it
        rows.append([float(f) for f in fields])
        for j, f in enumerate(fields):
            mantissa, _, exponent = f.lower().partition("e")
            integer[j] = integer[j] and "." not in mantissa and not exponent
            if len(decimals[j]) < 2:
                decimals[j].add(len(mantissa.partition(".")[2]))

    take(line)
    for text in lines:
        if len(rows) >= MAX_ROWS:
            break
        if text and not text.startswith(COMMENT):
            take(text)
    table = np.array(rows, dtype=float).reshape(len(rows), len(names))
    columns: dict[str, _Column] = {}
    for j, name in enumerate(names):
        seen = decimals[j]
        columns.setdefault(name, _Column(table[:, j], integer[j],
                                         next(iter(seen)) if len(seen) == 1 else None))
    return header_line, delimiter, names, banner, columns, header.endswith(delimiter)


# --- guessing ------------------------------------------------------------------------

def _split_unit(name: str) -> tuple[str, str | None]:
    """(bare name, printed unit or None): ``roll_deg`` -> (``roll``, ``deg``)."""
    low = name.strip().lower()
    bracket = re.fullmatch(r"(.+?)[\s_\-.]*[\[(]\s*([^\])]+?)\s*[\])]", low)
    if bracket and bracket[2] in NAME_UNITS:
        return bracket[1], NAME_UNITS[bracket[2]]
    parts = re.split(r"[_\-.\s]+", low)
    for n in (2, 1):
        if len(parts) > n:
            suffix = "_".join(parts[-n:])
            if suffix in NAME_UNITS:
                return "_".join(parts[:-n]), NAME_UNITS[suffix]
    return low, None


def _bare(name: str) -> str:
    return re.sub(r"[_\-.\s]+", "", name)


def _by_name(name: str) -> tuple[str | None, str | None, str | None]:
    """(run-log column or None, unit from the name or None, why not placed or None: an
    :data:`AMBIGUOUS` entry's why)."""
    base, unit = _split_unit(name)
    bare = _bare(base)
    for pattern, target, implied in NAME_RULES:
        m = re.fullmatch(pattern, bare)
        if m is not None:
            if "axis" in m.groupdict():
                target = target.format(axis=m["axis"])
            if unit is None and implied is None and "rpm" in bare:
                implied = "rpm"
            return target, unit or implied, None
    for pattern, why, _ in AMBIGUOUS:
        if re.fullmatch(pattern, bare):
            return None, unit, why
    return None, unit, None


@dataclass(frozen=True)
class _Context:
    """What guesses need beyond the column itself (from the twin's default parameters)."""

    params: Params
    control_dt: float
    """[s]"""
    supply_v: float
    gyro_lsb_per_dps: float
    accel_lsb_per_g: float
    gyro_range_dps: int
    accel_range_g: int
    gyro: np.ndarray | None
    """Run-log rows holding the gyro's counts (``imu_g*``), or None: no gyro mapped."""


def _context(columns: dict[str, _Column], targets: dict[str, str]) -> _Context:
    from twin.params import Params
    from twin.sensor_params import ACCEL_RANGES_G, GYRO_RANGES_DPS

    p = Params()
    rows = None
    gyro = {t: n for n, t in targets.items() if t in ("imu_gx", "imu_gy", "imu_gz")}
    if {"imu_gx", "imu_gy"} <= set(gyro) and all(columns[n].integer for n in gyro.values()):
        from twin import runlog

        rows = runlog.empty(len(columns[gyro["imu_gx"]].values))
        rows["imu_gz"] = 0  # no z rate: the default mounting needs none for x and y
        for t, n in gyro.items():
            rows[t] = columns[n].values
    return _Context(p, p.timing.control_dt, p.motor_rw.supply_voltage,
                    GYRO_RANGES_DPS[p.imu.gyro_range_dps], ACCEL_RANGES_G[p.imu.accel_range_g],
                    p.imu.gyro_range_dps, p.imu.accel_range_g, rows)


def _median_step(v: np.ndarray) -> float | None:
    """The median step of a column that never goes back, if it is positive and finite,
    else None."""
    steps = np.diff(v)
    if len(steps) == 0 or not np.isfinite(steps).all() or (steps < 0).any():
        return None
    step = float(np.median(steps))
    return step if step > 0 else None


def _time_unit(step: float, ctx: _Context) -> str:
    """The time unit that makes ``step`` closest to the control period (factor-wise)."""
    return min(("s", "ms", "us"),
               key=lambda u: abs(math.log(step * _US[u] * 1e-6 / ctx.control_dt)))


_US = {"s": 1e6, "ms": 1e3, "us": 1.0}


def _guess_time(name: str, col: _Column, unit: str | None, ctx: _Context,
                why_name: str) -> ColumnGuess:
    step = _median_step(col.values)
    period = f"the {ctx.control_dt * 1e3:g} ms control period"
    if step is None:
        if unit in _US:
            return ColumnGuess(name, "t_us", unit, reason=f"{why_name}; it goes back or "
                               "stands still: check the column")
        return ColumnGuess(name, None, reason=f"{why_name}, but it goes back or stands "
                           "still, and the name gives no unit",
                           hint='{ to = "t_us", unit = "ms" }')
    best = _time_unit(step, ctx)
    if unit in _US:
        data = (f"steps by {step:g}: {period}" if best == unit else
                f"but it steps by {step:g}, which fits {best} at {period}: check")
        return ColumnGuess(name, "t_us", unit, reason=f"{why_name}; {data}")
    return ColumnGuess(name, "t_us", best,
                       reason=f"{why_name}; steps by {step:g} (median): {best} at {period}")


def _guess_angle(name: str, col: _Column, target: str, unit: str | None,
                 ctx: _Context) -> ColumnGuess:
    res = _resolution(col)
    m = col.max_abs
    if unit in ("rad", "deg", "mrad"):
        note = "guessed from the name"
        if unit == "rad" and m > math.pi / 2:
            note += f"; but |max| = {m:g} > pi/2: deg?"
        return ColumnGuess(name, target, unit, resolution=res, reason=note + _res_note(col))
    if unit is not None:
        return ColumnGuess(name, None, reason=f"an angle printed in {unit}?",
                           hint=f'{{ to = "{target}", unit = "deg" }}')
    if m > math.pi / 2:
        return ColumnGuess(name, target, "deg", resolution=res,
                           reason=f"|max| = {m:g} > pi/2 (a fallen robot's 90 deg in rad): "
                                  "deg" + _res_note(col))
    if ctx.gyro is not None:
        from telemetry.replay.consistency import gyro_angle_ratio

        rows = ctx.gyro.copy()
        rows[target] = col.values
        k = abs(gyro_angle_ratio(rows, ctx.params, target.removeprefix("est_")))
        for u, expected in (("rad", 1.0), ("deg", 180.0 / math.pi)):
            if 0 < k < math.inf and abs(math.log(k / expected)) < math.log(GYRO_WINDOW):
                return ColumnGuess(name, target, u, resolution=res, reason=(
                    f"|max| = {m:g}; it turns {k:.3g} printed units per rad of the "
                    f"integrated gyro (at imu.gyro_range_dps = {ctx.gyro_range_dps}): {u}"
                    + _res_note(col)))
    return ColumnGuess(name, target, "rad", resolution=res, reason=(
        f"|max| = {m:g}: rad, or deg if the robot never leaned more than {m:g} deg: "
        "check" + _res_note(col)))


def _guess_duty(name: str, col: _Column, target: str, unit: str | None) -> ColumnGuess:
    m = col.max_abs
    if unit in ("-", "%"):
        return ColumnGuess(name, target, unit, resolution=_resolution(col),
                           reason="guessed from the name" + _res_note(col))
    if col.integer:
        bits = next((b for b in range(8, 17) if m <= 2**b - 1), None)
        if bits is None:
            return ColumnGuess(name, None, reason=f"|max| = {m:g}: too large for a PWM "
                               "compare value", hint=f'{{ to = "{target}", unit = "-" }}')
        top = 2**bits - 1
        how = f"|max| = {m:g}" if m == top else f"|max| = {m:g} <= {top}"
        return ColumnGuess(name, target, "-", scale=1.0 / top, resolution=1,
                           reason=f"{how}: {bits}-bit PWM compare value? (scale 1/{top}; "
                                  "check the timer's top)")
    if m <= 1.0:
        return ColumnGuess(name, target, "-", resolution=_resolution(col),
                           reason=f"|max| = {m:g} <= 1: a duty" + _res_note(col))
    if m <= 100.0:
        return ColumnGuess(name, target, "%", resolution=_resolution(col),
                           reason=f"|max| = {m:g} <= 100: per cent?" + _res_note(col))
    return ColumnGuess(name, None, reason=f"|max| = {m:g}, not integers: a duty in which "
                       "unit?", hint=f'{{ to = "{target}", unit = "-", scale = 1.0 }}')


def _guess_imu(name: str, col: _Column, target: str, unit: str | None,
               ctx: _Context) -> ColumnGuess:
    gyro = target.startswith("imu_g")
    key = (f"imu.gyro_range_dps = {ctx.gyro_range_dps}" if gyro
           else f"imu.accel_range_g = {ctx.accel_range_g}")
    per = {"deg/s": ctx.gyro_lsb_per_dps, "rad/s": ctx.gyro_lsb_per_dps * 180.0 / math.pi}
    if (gyro and unit in per) or (not gyro and unit == "g"):
        scale = ctx.accel_lsb_per_g if unit == "g" else per[str(unit)]
        return ColumnGuess(name, target, "count", scale=scale,
                           reason=f"printed in {unit} (the name): counts at {key}, "
                                  "the twin's default: check [sensors]")
    if unit in (None, "count") and col.integer:
        return ColumnGuess(name, target, "count",
                           reason=f"guessed from the name; raw counts: full scale {key}?")
    return ColumnGuess(name, None, reason="not integer counts: a "
                       + ("rate" if gyro else "specific force") + " in which unit? imu_* "
                       "columns take counts (scale = counts per printed unit)",
                       hint=f'{{ to = "{target}", unit = "count", scale = 1.0 }}')


def _guess_battery(name: str, col: _Column, unit: str | None, ctx: _Context) -> ColumnGuess:
    if unit in ("V", "mV"):
        return ColumnGuess(name, "battery_v", unit, reason="guessed from the name")
    median = float(np.median(col.values)) if len(col.values) else math.nan
    if not median > 0:
        return ColumnGuess(name, None, reason="guessed from the name, but its values are "
                           "not a voltage", hint='{ to = "battery_v", unit = "V" }')
    best = min(("V", "mV"), key=lambda u: abs(math.log(median * (1e-3 if u == "mV" else 1.0)
                                                       / ctx.supply_v)))
    return ColumnGuess(name, "battery_v", best, reason=(
        f"median {median:g}: {best} for a {ctx.supply_v:g} V supply"))


def _guess_other(name: str, col: _Column, target: str, unit: str | None) -> ColumnGuess:
    """Rates, speeds, seq, encoders: the unit from the name (or the table) only."""
    from telemetry.csvlog import UNITS
    from twin import runlog

    run_unit = next(c.unit for c in runlog.COLUMNS if c.name == target)
    accepted = UNITS.get(run_unit, {})
    if target.startswith("enc_") and not col.integer:
        return ColumnGuess(name, None, reason="not integer counts: an encoder in which "
                           "unit?", hint=f'{{ to = "{target}", unit = "count" }}')
    if unit in accepted:
        extra = ("; counts per turn: [sensors] encoders."
                 f"{'rw' if target == 'enc_rw' else 'wheel'}_counts_per_rev"
                 if target.startswith("enc_") else "")
        if target == "est_wheel_speed":
            extra = ("; the run log's wheel speed is relative to the ground, not the body "
                     "(section 9.1): check")
        return ColumnGuess(name, target, unit, resolution=None if col.integer
                           else _resolution(col), reason="guessed from the name" + extra)
    return ColumnGuess(name, None, reason=f"{target} in which unit? "
                       f"({', '.join(accepted)})",
                       hint=f'{{ to = "{target}", unit = "{next(iter(accepted))}" }}')


def _resolution(col: _Column) -> float | None:
    return 10.0 ** -col.decimals if col.decimals and not col.integer else None


def _res_note(col: _Column) -> str:
    r = _resolution(col)
    return f"; printed %.{col.decimals}f" if r is not None else ""


def _guess(name: str, col: _Column, target: str, unit: str | None,
           ctx: _Context) -> ColumnGuess:
    if target == "t_us":
        return _guess_time(name, col, unit, ctx, "guessed from the name")
    if target in ("est_roll", "est_pitch"):
        return _guess_angle(name, col, target, unit, ctx)
    if target.startswith("duty_"):
        return _guess_duty(name, col, target, unit)
    if target.startswith("imu_"):
        return _guess_imu(name, col, target, unit, ctx)
    if target == "battery_v":
        return _guess_battery(name, col, unit, ctx)
    return _guess_other(name, col, target, unit)


def draft_column_map(path: str | Path) -> ColumnMapDraft:
    """Draft the column map of a printf-CSV log (or a recorder journal of its lines).

    Raises
    ------
    InputError
        Missing, empty or unreadable file, binary data, a run-log CSV (no map needed), no
        header line, or no column the draft can place (a map needs one).
    """
    path = existing_log(path)
    try:
        kind = textlog.content_kind(_chunks(path), None)
        if kind == "raw":
            raise InputError(f"{path}: binary data, not a text log (telemetry info reads "
                             "frames without a column map)")
        if kind == "csv":
            raise InputError(f"{path}: a run-log CSV, read as it is: it needs no column map")
        header_line, delimiter, names, banner, columns, trailing = _read(path)
    except JournalError as exc:
        raise InputError(str(exc)) from None
    except OSError as exc:
        raise InputError(f"{path}: {exc.strerror or exc}") from None

    named: dict[str, tuple[str | None, str | None, str | None]] = {
        n: _by_name(n) for n in columns}
    targets = {n: t for n, (t, _, _) in named.items() if t is not None}
    ctx = _context(columns, targets)
    guesses: list[ColumnGuess] = []
    taken: dict[str, str] = {}
    for j, name in enumerate(names):
        col = columns[name]
        target, unit, why = named[name]
        if names.index(name) != j:
            guess = ColumnGuess(name, None, reason=f"a second column named {name!r}: "
                                "the map reads the first")
        elif target is None and j == 0 and "t_us" not in targets.values() and \
                _median_step(col.values) is not None:
            guess = _guess_time(name, col, None, ctx, "the first column, and it only grows")
        elif target is None:
            guess = ColumnGuess(name, None, reason=why or "unknown name: map it or leave it "
                                "in [csv] ignore", hint=_hint(why))
        else:
            guess = _guess(name, col, target, unit, ctx)
        if guess.target is not None and guess.target in taken:
            guess = ColumnGuess(name, None, reason=f"also guessed {guess.target}, which "
                                f"{taken[guess.target]!r} fills")
        if guess.target is not None:
            taken[guess.target] = name
        guesses.append(guess)
    if not taken:
        shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
        raise InputError(f"{path}: no column the draft can place (header line {header_line}: "
                         f"{shown}); write the map by hand (docs/telemetry-format.md, "
                         "section 9)")
    return ColumnMapDraft(
        str(path), header_line, delimiter, tuple(guesses),
        rows=len(next(iter(columns.values())).values),
        banner=tuple(banner.kept[:BANNER_SHOWN]), banner_lines=banner.count,
        sensors=_sensors(set(taken), [b for _, b in banner.kept], ctx),
        calibration=_calibration(banner.kept), trailing_delimiter=trailing)


def _hint(why: str | None) -> str | None:
    """The map entry offered for an :data:`AMBIGUOUS` name (by its why), else None."""
    return next((hint for _, reason, hint in AMBIGUOUS if reason == why), None)


def _sensors(targets: set[str], banner: list[str], ctx: _Context) -> tuple[
        tuple[str, int, str], ...]:
    """The ``[sensors]`` keys the mapped columns depend on, with a banner's value if
    it prints one (``1000 cpr``, ``250dps``, ``2g``), else the twin's default."""
    from twin.sensor_params import ACCEL_RANGES_G, GYRO_RANGES_DPS

    text = " ".join(banner)
    enc = re.search(r"(\d+)\s*(cpr|counts?\s*/\s*rev|counts? per rev)", text, re.I)
    dps = re.search(r"(\d+)\s*(dps|deg/s)", text, re.I)
    gee = re.search(r"(\d+)\s*g\b", text)
    p = ctx.params
    out: list[tuple[str, int, str]] = []

    def offer(key: str, default: int, found: re.Match[str] | None, allowed: Iterable[int],
              what: str) -> None:
        if found is not None and int(found[1]) in allowed:
            out.append((key, int(found[1]), f"{what}; the banner says {found[0]!r}"))
        else:
            out.append((key, default, f"{what}; the twin's default"))

    for t, side in (("enc_rw", "rw"), ("enc_wheel", "wheel")):
        if t in targets:
            offer(f"encoders.{side}_counts_per_rev",
                  getattr(p.encoders, f"{side}_counts_per_rev"), enc, range(1, 1 << 24),
                  f"{t}: counts per output revolution")
    if targets & {"imu_gx", "imu_gy", "imu_gz"}:
        offer("imu.gyro_range_dps", ctx.gyro_range_dps, dps, GYRO_RANGES_DPS,
              f"one of {', '.join(map(str, GYRO_RANGES_DPS))}")
    if targets & {"imu_ax", "imu_ay", "imu_az"}:
        offer("imu.accel_range_g", ctx.accel_range_g, gee, ACCEL_RANGES_G,
              f"one of {', '.join(map(str, ACCEL_RANGES_G))}")
    return tuple(out)


def _calibration(banner: list[tuple[int, str]]) -> tuple[int, str, tuple[str, ...]] | None:
    """A ``[calibration]`` banner pattern from the first banner line holding numbers
    (one with a calibration word first): each number a group, the first four named
    by :data:`CALIBRATION_ORDER` (a guess)."""
    order = CALIBRATION_ORDER
    numbered = [(i, line) for i, line in banner if any(_is_number(t) for t in line.split())]
    if not numbered:
        return None
    i, line = next(((i, s) for i, s in numbered if _CAL_WORDS.search(s)), numbered[0])
    parts, names = [], []
    for token in line.split():
        if _is_number(token) and len(names) < len(order):
            names.append(order[len(names)])
            parts.append(rf"(?P<{names[-1]}>\S+)")
        else:
            parts.append(r"\S+" if _is_number(token) else re.escape(token))
    return i, " ".join(parts), tuple(names)


# --- writing -------------------------------------------------------------------------

def _key(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else _string(name)


def _string(text: str) -> str:
    """A TOML string: literal (no escapes) when it can be, else basic."""
    if "'" not in text and not any(ord(c) < 32 for c in text):
        return f"'{text}'"
    out = text.replace("\\", "\\\\").replace('"', '\\"')
    return '"' + "".join(c if ord(c) >= 32 else f"\\u{ord(c):04x}" for c in out) + '"'


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def _comment(text: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in text)


def _render(d: ColumnMapDraft) -> str:
    placed = [c for c in d.columns if c.target is not None]
    lines = [
        f"# DRAFT column map of {_comment(d.path)}, written by `telemetry columns`",
        "# (docs/telemetry-format.md, section 9). Every mapped column below is a GUESS, its",
        "# reason in the trailing comment: check each one. What no log tells, check yourself:",
        "#  - signs: an axis mounted or wired the other way round needs sign = -1 (section",
        "#    9.1 gives the run log's axes); `telemetry replay LOG --columns THIS` names a",
        "#    sign or scale the log's own signals disagree on (its consistency line);",
        "#  - [sensors]: encoder counts per revolution (encoders.rw_counts_per_rev,",
        "#    encoders.wheel_counts_per_rev), gyro and accelerometer full scale",
        "#    (imu.gyro_range_dps, imu.accel_range_g), a rotated IMU (imu.mount_roll_deg,",
        "#    mount_pitch_deg, mount_yaw_deg); any imu.*, encoders.* or estimator.* field of",
        "#    twin/sensor_params.py may be set there;",
        "#  - columns it could not place: commented out below and in [csv] ignore (to map",
        "#    one, uncomment its line, fill in `to` and `unit`, and take it out of ignore).",
        f"# Header: line {d.header_line}; {len(placed)} of {len(d.columns)} columns mapped, "
        f"guessed from {d.rows} data rows.",
    ]
    if "t_us" not in {c.target for c in placed}:
        lines.append("# No time column found: map the one that holds time to t_us.")
    if d.banner_lines:
        lines += ["#", f"# The {d.banner_lines} line(s) before the header (the boot banner):"]
        lines += [f"#   {i:>3}: {_comment(b)}" for i, b in d.banner]
        if d.banner_lines > len(d.banner):
            lines.append(f"#   ... and {d.banner_lines - len(d.banner)} more")
    lines += ["", "[csv]", f"delimiter = {_string(d.delimiter)}"]
    if d.ignored:
        empty = f"; '': the empty field after the last {d.delimiter!r}" \
            if d.trailing_delimiter else ""
        lines.append("ignore = [" + ", ".join(_string(n) for n in d.ignored)
                     + f"]   # not placed: see [columns]{_comment(empty)}")
    lines += ["", "[columns]"]
    width = max(len(_key(c.name)) for c in d.columns)
    for c in d.columns:
        if c.target is None:
            spec = c.hint or '{ to = "?", unit = "?" }'
            lines.append(f"# {_key(c.name):<{width}} = {spec}   # {c.reason}")
            continue
        spec = f'to = "{c.target}", unit = "{c.unit}"'
        if c.scale is not None:
            spec += f", scale = {_number(c.scale)}"
        if c.resolution is not None:
            spec += f", resolution = {_number(c.resolution)}"
        lines.append(f"{_key(c.name):<{width}} = {{ {spec} }}   # {c.reason}")
    lines += ["", "[sensors]   # the logging robot's sensor facts: uncomment what you know"]
    for key, value, why in d.sensors:
        lines.append(f'# "{key}" = {value}   # {_comment(why)}')
    if d.calibration is not None:
        i, pattern, names = d.calibration
        lines += ["", f"# Banner line {i} holds numbers. If they are the level calibration "
                  "the firmware", "# applies, uncomment this (which number is which key is "
                  "a guess; units too):", "# [calibration]", f"# banner = {_string(pattern)}"]
        for name in names:
            unit = "count" if "gyro" in name else "deg" if "deg" in pattern else "rad"
            lines.append(f'# {name:<10} = {{ unit = "{unit}" }}')
        for name in CALIBRATION_ORDER[len(names):]:
            lines.append(f'# {name:<10} = {{ value = 0.0, unit = "deg" }}'
                         if "gyro" not in name else
                         f'# {name:<10} = {{ value = 0.0, unit = "count" }}')
    return "\n".join(lines) + "\n"
