"""Export a run log for the viewers robotics users already have: Foxglove (MCAP) and
PlotJuggler (CSV).

MCAP (:func:`write_mcap`): one channel per signal group of the run-log schema
(:data:`GROUPS`: tilt angles, body rates, wheel speeds, duties, motor torques, raw IMU
counts, encoder counts, battery, status counters), each message a JSON object whose
fields are the run-log column names in the schema's units (``twin.runlog.COLUMNS``),
described by a JSON Schema that Foxglove's Plot and Raw Message panels read. A column
that is NaN in every row (a field log has no true state) is left out of its group's
schema; a NaN in a single row is left out of that message (JSON has no NaN). The body's
attitude goes on ``/tf`` as a ``foxglove.FrameTransform`` (``world`` → ``body``, from the
onboard estimate, else the true state), so a 3D panel shows the robot tilt. Log and
publish times are the MCU time ``t_us`` in ns. The firmware header, the decoder's
statistics and what was exported are file metadata. A replay's aligned table
(``aligned.csv`` in a ``telemetry replay --out`` folder) adds a ``/replay`` channel with
its ``real.*`` and ``twin.*`` columns.

PlotJuggler (:func:`write_plotjuggler`): a CSV with a header row and the time in seconds
since the first row as the first column (monotonic, as PlotJuggler's CSV loader wants),
then every column that holds data.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin import runlog

_STATE_GROUP = {
    "roll": "tilt",
    "pitch": "tilt",
    "roll_rate": "rates",
    "pitch_rate": "rates",
    "rw_speed": "wheel_speeds",
    "wheel_speed": "wheel_speeds",
}

GROUPS: dict[str, tuple[str, ...]] = {
    "tilt": tuple(f"{p}_{s}" for p in ("true", "est") for s in runlog.STATE_NAMES
                  if _STATE_GROUP[s] == "tilt"),
    "rates": tuple(f"{p}_{s}" for p in ("true", "est") for s in runlog.STATE_NAMES
                   if _STATE_GROUP[s] == "rates"),
    "wheel_speeds": tuple(f"{p}_{s}" for p in ("true", "est") for s in runlog.STATE_NAMES
                          if _STATE_GROUP[s] == "wheel_speeds"),
    "duties": runlog.INPUT_NAMES,
    "torques": ("torque_rw", "torque_wheel"),
    "imu_raw": tuple(f"imu_{a}" for a in runlog.IMU_AXES),
    "encoders": ("enc_rw", "enc_wheel"),
    "battery": ("battery_v",),
    "status": ("seq", "loop_overruns", "tx_drops"),
}
"""Channel (topic ``/<group>``) → the run-log columns it carries. Every column but the
time base ``t_us`` is in exactly one group (checked by the tests)."""

FRAME_TRANSFORM_SCHEMA: dict[str, Any] = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": {"type": "object", "properties": {
            a: {"type": "number"} for a in "xyz"}},
        "rotation": {"type": "object", "properties": {
            a: {"type": "number"} for a in "xyzw"}},
    },
}
"""The fields of Foxglove's ``foxglove.FrameTransform`` message (JSON encoding)."""

_UNIT = {c.name: c.unit for c in runlog.COLUMNS}
_DOC = {c.name: c.doc for c in runlog.COLUMNS}


class ExportError(ValueError):
    """An export that cannot be written (missing package, empty log, bad replay table)."""


@dataclass
class ExportStats:
    """What an export wrote."""

    path: str
    rows: int
    channels: dict[str, int] = field(default_factory=dict)
    """Topic → number of messages."""
    fields: dict[str, list[str]] = field(default_factory=dict)
    """Topic → the fields its schema declares."""

    def to_json(self) -> dict[str, Any]:
        return {"path": self.path, "rows": self.rows, "channels": self.channels,
                "fields": self.fields}


def group_schema(group: str, columns: Sequence[str]) -> dict[str, Any]:
    """JSON Schema of one signal group's messages: the columns with unit and meaning."""
    props: dict[str, Any] = {"t_us": {"type": "integer", "description": "MCU time [us]"}}
    for name in columns:
        kind = "integer" if name.startswith(("imu_", "enc_")) or name in GROUPS["status"] \
            else "number"
        props[name] = {"type": kind, "description": f"{_DOC[name]} [{_UNIT[name]}]"}
    return {"title": f"unicycle.{group}", "type": "object", "properties": props}


def _has_data(rows: np.ndarray, name: str) -> bool:
    col = rows[name]
    return bool(np.issubdtype(col.dtype, np.integer) or np.isfinite(col).any())


def _json_value(value: Any) -> int | float | None:
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return int(value)


def attitude_quaternion(roll: float, pitch: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the body's orientation ``R = Rx(φ) Ry(ψ)`` (yaw 0; the
    twin's convention ``R = Rz(γ) Rx(φ) Ry(ψ)``, ``twin/kinematics.py``)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    # q = qx(φ) ⊗ qy(ψ) with qx = (sr, 0, 0, cr), qy = (0, sp, 0, cp)
    return (sr * cp, cr * sp, sr * sp, cr * cp)


def _attitude_columns(rows: np.ndarray) -> tuple[str, str] | None:
    for prefix in ("est", "true"):
        names = (f"{prefix}_roll", f"{prefix}_pitch")
        if all(_has_data(rows, n) for n in names):
            return names
    return None


def _stringify(meta: Mapping[str, Any]) -> dict[str, str]:
    return {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()}


def write_mcap(rows: np.ndarray, path: str | Path, *,
               metadata: Mapping[str, Mapping[str, Any]] | None = None,
               aligned: Mapping[str, np.ndarray] | None = None) -> ExportStats:
    """Write a run-log table as an MCAP file Foxglove opens (module docstring).

    Parameters
    ----------
    rows
        Run-log table (``twin.runlog.DTYPE``), in logged order.
    path
        The ``.mcap`` file to write.
    metadata
        Named metadata records (e.g. ``{"header": {...}, "decode": {...}}``); values that
        are not strings are stored as JSON.
    aligned
        A replay's aligned table by column (``t_us``, ``real.*``, ``twin.*``, …), written
        to the ``/replay`` channel.

    Raises
    ------
    ExportError
        The ``mcap`` package is missing, the table is empty, or ``aligned`` has no
        ``t_us``.
    """
    try:
        from mcap.writer import Writer
    except ImportError:
        raise ExportError("MCAP export needs the 'mcap' package: "
                          "pip install 'unicycle-twin[export]'") from None
    if not len(rows):
        raise ExportError("the log has no rows")
    if aligned is not None and "t_us" not in aligned:
        raise ExportError("the replay table has no t_us column")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stats = ExportStats(str(path), len(rows))
    t_ns = rows["t_us"].astype(np.int64) * 1000
    with path.open("wb") as fh:
        writer = Writer(fh)
        writer.start(profile="", library="unicycle-twin")
        try:
            for group, names in GROUPS.items():
                present = [n for n in names if _has_data(rows, n)]
                if not present:
                    continue
                topic = f"/{group}"
                schema = writer.register_schema(
                    f"unicycle.{group}", "jsonschema",
                    json.dumps(group_schema(group, present)).encode())
                channel = writer.register_channel(topic, "json", schema)
                columns = [rows[n].tolist() for n in present]
                for i, values in enumerate(zip(*columns, strict=True)):
                    msg: dict[str, Any] = {"t_us": int(rows["t_us"][i])}
                    for name, value in zip(present, values, strict=True):
                        v = _json_value(value)
                        if v is not None:
                            msg[name] = v
                    writer.add_message(channel, int(t_ns[i]), json.dumps(msg).encode(),
                                       int(t_ns[i]), sequence=i)
                stats.channels[topic] = len(rows)
                stats.fields[topic] = present
            _write_attitude(writer, rows, t_ns, stats)
            if aligned is not None:
                _write_aligned(writer, aligned, stats)
            for name, record in (metadata or {}).items():
                writer.add_metadata(name, _stringify(record))
            writer.add_metadata("export", _stringify(
                {"rows": len(rows), "channels": stats.channels}))
        finally:
            writer.finish()  # a file without its footer is unreadable for many tools
    return stats


def _write_attitude(writer: Any, rows: np.ndarray, t_ns: np.ndarray,
                    stats: ExportStats) -> None:
    names = _attitude_columns(rows)
    if names is None:
        return
    schema = writer.register_schema("foxglove.FrameTransform", "jsonschema",
                                    json.dumps(FRAME_TRANSFORM_SCHEMA).encode())
    channel = writer.register_channel("/tf", "json", schema, {"source": names[0][:-5]})
    sent = 0
    for i, (roll, pitch) in enumerate(zip(rows[names[0]].tolist(), rows[names[1]].tolist(),
                                          strict=True)):
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            continue
        x, y, z, w = attitude_quaternion(roll, pitch)
        ns = int(t_ns[i])
        msg = {"timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
               "parent_frame_id": "world", "child_frame_id": "body",
               "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
               "rotation": {"x": x, "y": y, "z": z, "w": w}}
        writer.add_message(channel, ns, json.dumps(msg).encode(), ns, sequence=i)
        sent += 1
    stats.channels["/tf"] = sent
    stats.fields["/tf"] = list(FRAME_TRANSFORM_SCHEMA["properties"])


def _write_aligned(writer: Any, aligned: Mapping[str, np.ndarray], stats: ExportStats) -> None:
    names = [n for n in aligned if n != "t_us"
             and np.issubdtype(np.asarray(aligned[n]).dtype, np.number)]
    props = {n: {"type": "number"} for n in ["t_us", *names]}
    schema = writer.register_schema("unicycle.replay", "jsonschema", json.dumps(
        {"title": "unicycle.replay", "type": "object", "properties": props}).encode())
    channel = writer.register_channel("/replay", "json", schema)
    t_us = np.asarray(aligned["t_us"]).astype(np.int64)
    columns = [np.asarray(aligned[n]).tolist() for n in names]
    for i, values in enumerate(zip(*columns, strict=True)):
        msg: dict[str, Any] = {"t_us": int(t_us[i])}
        for name, value in zip(names, values, strict=True):
            v = _json_value(value)
            if v is not None:
                msg[name] = v
        ns = int(t_us[i]) * 1000
        writer.add_message(channel, ns, json.dumps(msg).encode(), ns, sequence=i)
    stats.channels["/replay"] = len(t_us)
    stats.fields["/replay"] = ["t_us", *names]


def read_aligned(folder: str | Path) -> dict[str, np.ndarray]:
    """A replay's aligned table (``aligned.csv`` in a ``telemetry replay --out`` folder).

    Raises
    ------
    ExportError
        No ``aligned.csv`` there, or it does not parse.
    """
    path = Path(folder) / "aligned.csv"
    if not path.is_file():
        raise ExportError(f"{folder}: no aligned.csv (write one with telemetry replay --out)")
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if not header:
            raise ExportError(f"{path}: empty file")
        records = list(reader)
    table: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        try:
            table[name] = np.array([float(r[j]) if r[j] != "" else math.nan for r in records])
        except (ValueError, IndexError):
            continue  # a text column (e.g. a label): not plottable, not exported
    if "t_us" not in table:
        raise ExportError(f"{path}: no t_us column")
    return table


def write_plotjuggler(rows: np.ndarray, path: str | Path) -> ExportStats:
    """Write a run-log table as a PlotJuggler CSV: ``time_s`` (since the first row) first,
    then every column that holds data, in the schema's order and units.

    Raises
    ------
    ExportError
        The table is empty.
    """
    if not len(rows):
        raise ExportError("the log has no rows")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [n for n in runlog.COLUMN_NAMES if _has_data(rows, n)]
    t_us = rows["t_us"].astype(np.int64)
    time_s = ((t_us - t_us[0]) * 1e-6).tolist()
    columns = [rows[n].tolist() for n in names]
    with path.open("w", newline="", encoding="utf-8") as fh:
        out = csv.writer(fh, lineterminator="\n")
        out.writerow(["time_s", *names])
        for t, values in zip(time_s, zip(*columns, strict=True), strict=True):
            out.writerow([repr(t), *("" if isinstance(v, float) and not math.isfinite(v)
                                     else repr(v) if isinstance(v, float) else v
                                     for v in values)])
    return ExportStats(str(path), len(rows), {"csv": len(rows)}, {"csv": ["time_s", *names]})


FORMAT_OF_SUFFIX = {".mcap": "mcap", ".csv": "plotjuggler"}
"""The format an output file's extension names (``export_log`` with ``fmt=None``)."""


def export_log(path: str | Path, output: str | Path, fmt: str | None = None, *,
               column_map: Any = None, replay_dir: str | Path | None = None) -> ExportStats:
    """Read any log ``telemetry decode`` reads (or a run-log CSV from ``twin simulate``)
    and export it; ``fmt`` is ``"mcap"`` or ``"plotjuggler"``, by default the one the
    output's extension names (:data:`FORMAT_OF_SUFFIX`).

    Raises
    ------
    telemetry.sources.InputError
        The log cannot be read.
    ExportError
        Unknown format, a format the output's extension contradicts (``x.mcap`` as
        PlotJuggler CSV), or the export cannot be written.
    """
    fmt = output_format(output, fmt)
    rows, metadata = _read_log(Path(path), column_map)
    if fmt == "plotjuggler":
        if replay_dir is not None:
            raise ExportError("--replay goes with --format mcap")
        return write_plotjuggler(rows, output)
    aligned = read_aligned(replay_dir) if replay_dir is not None else None
    return write_mcap(rows, output, metadata=metadata, aligned=aligned)


def output_format(output: str | Path, fmt: str | None) -> str:
    """The export format for ``output``: ``fmt`` checked against the file's extension,
    or the extension's format when ``fmt`` is None."""
    if fmt is not None and fmt not in ("mcap", "plotjuggler"):
        raise ExportError(f"format: expected mcap or plotjuggler, got {fmt!r}")
    suffix = Path(output).suffix.lower()
    named = FORMAT_OF_SUFFIX.get(suffix)
    if fmt is None:
        if named is None:
            raise ExportError(f"{output}: cannot tell the format from the extension "
                              "(.mcap or .csv); give --format mcap or plotjuggler")
        return named
    if named is not None and named != fmt:
        raise ExportError(f"{output}: a {suffix} file is not {fmt}; "
                          f"name it .{'mcap' if fmt == 'mcap' else 'csv'} or drop --format")
    return fmt


def _read_log(path: Path, column_map: Any) -> tuple[np.ndarray, dict[str, dict[str, Any]]]:
    from telemetry.replay.logs import load_log

    log = load_log(path, columns=column_map) if column_map is not None else load_log(path)
    metadata: dict[str, dict[str, Any]] = {"log": {"path": str(path), "rows": len(log.rows)}}
    if log.header is not None:
        metadata["header"] = log.header.to_json()
    if log.decode:
        metadata["decode"] = dict(log.decode)
    return log.rows, metadata
