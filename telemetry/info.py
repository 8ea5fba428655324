"""Human-readable text for ``telemetry info`` (the JSON form is ``DecodeResult.to_json``).

Everything the JSON counts as a problem is shown: rejected frames and stream events of a
binary log, bad lines, bad values, time going backwards and the timestamp irregularities
(:mod:`telemetry.timing`) of a text log, and the damaged stretches a journal reader
skipped, with where they were.
"""

from __future__ import annotations

from typing import Any


def format_info(report: dict[str, Any]) -> str:
    """A few aligned lines summarising a decode report."""
    lines = [
        f"file            {report['file']} ({report['kind']})",
        f"bytes           {report['bytes']}",
    ]
    if "lines" in report:
        lines += _text_lines(report)
    else:
        lines += _frame_lines(report)
    if "firmware" in report:
        fw = report["firmware"]
        lines.append(f"firmware        {fw['firmware']!r}, control period {fw['control_dt_us']} us")
    if "journal" in report:
        lines += _journal_lines(report["journal"])
    return "\n".join(lines)


def _frame_lines(report: dict[str, Any]) -> list[str]:
    lines = [
        f"frames          {report['frames']}  {report.get('frames_by_type', '')}",
        f"duration        {report['duration_s']:.3f} s"
        + (f"  ({report['rate_hz']:.2f} frames/s)" if report.get("rate_hz") else ""),
        f"crc errors      {report['crc_errors']}",
        f"resyncs         {report['resyncs']}",
        f"seq gaps        {report['seq_gaps']}  ({report['dropped_frames']} frames dropped)",
        f"time backwards  {report.get('time_backwards', 0)}",
    ]
    for key in ("rejects", "events"):
        for reason, tally in report.get(key, {}).items():
            if tally["count"]:
                offs = ", ".join(map(str, tally["first_offsets"]))
                lines.append(f"  {reason:<14}{tally['count']}  at bytes {offs}")
    return lines


def _at(where: list[int], unit: str) -> str:
    return f"  at {unit} {', '.join(map(str, where))}" if where else ""


def _text_lines(report: dict[str, Any]) -> list[str]:
    bad, values = report["bad_lines"], report["bad_values"]
    return [
        f"lines           {report['lines']}  ({report['frames']} rows, "
        f"{report.get('banner_lines', 0)} banner lines before the header)",
        f"duration        {report['duration_s']:.3f} s",
        f"bad lines       {bad['count']}" + _at(bad["first_lines"], "lines"),
        f"bad values      {values['count']}" + _at(values["first_rows"], "rows"),
        f"time backwards  {report['time_backwards']}"
        + _at(report.get("time_backwards_rows", []), "rows"),
        *_timestamp_lines(report.get("timestamps")),
        *_calibration_lines(report.get("calibration")),
    ]


def _calibration_lines(cal: dict[str, Any] | None) -> list[str]:
    """The column map's ``[calibration]`` values as read (printed units)."""
    if not cal:
        return []
    where = f"banner line {cal['line']}" if cal.get("line") else "column map"
    values = ", ".join(f"{k} {'not a number' if v is None else format(v, 'g')}"
                       for k, v in cal["printed"].items())
    return [f"calibration     {values}  (as printed, from the {where})"]


def _timestamp_lines(ts: dict[str, Any] | None) -> list[str]:
    if not ts:
        return []
    return [f"timestamps      period {ts['period_us']} us: {ts['steps']} steps, "
            f"{ts['jitter']} jitter, {ts['reversals']} reversals, {ts['gaps']} gaps "
            f"({ts['missing_rows']} rows missing)"]


def _journal_lines(j: dict[str, Any]) -> list[str]:
    lines = [f"journal         format {j.get('version', 1)}, {j['records']} records over "
             f"{j['host_span_s']:.1f} s, {j['disconnects']} disconnects"]
    skipped = j.get("skipped", {"count": 0, "bytes": 0, "first_offsets": []})
    lines.append(f"  skipped       {skipped['count']} damaged stretches, {skipped['bytes']} bytes"
                 + _at(skipped["first_offsets"], "bytes"))
    cut = f"  from byte {j['truncated_at']}" if j.get("truncated_at") is not None else ""
    lines.append(f"  truncated     {j['truncated_bytes']} bytes at the end{cut}")
    return lines
