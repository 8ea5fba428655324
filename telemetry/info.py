"""Human-readable text for ``telemetry info`` (the JSON form is ``DecodeResult.to_json``)."""

from __future__ import annotations

from typing import Any


def format_info(report: dict[str, Any]) -> str:
    """A few aligned lines summarising a decode report."""
    lines = [
        f"file            {report['file']} ({report['kind']})",
        f"bytes           {report['bytes']}",
        f"frames          {report['frames']}  {report.get('frames_by_type', '')}",
        f"duration        {report['duration_s']:.3f} s"
        + (f"  ({report['rate_hz']:.2f} frames/s)" if report.get("rate_hz") else ""),
        f"crc errors      {report['crc_errors']}",
        f"resyncs         {report['resyncs']}",
        f"seq gaps        {report['seq_gaps']}  ({report['dropped_frames']} frames dropped)",
    ]
    for key in ("rejects", "events"):
        for reason, tally in report.get(key, {}).items():
            if tally["count"]:
                offs = ", ".join(map(str, tally["first_offsets"]))
                lines.append(f"  {reason:<14}{tally['count']}  at bytes {offs}")
    for key in ("bad_lines", "bad_values"):
        if key in report and report[key]["count"]:
            where = report[key].get("first_lines") or report[key].get("first_rows")
            lines.append(f"  {key:<14}{report[key]['count']}  at {where}")
    if "firmware" in report:
        fw = report["firmware"]
        lines.append(f"firmware        {fw['firmware']!r}, control period {fw['control_dt_us']} us")
    if "journal" in report:
        j = report["journal"]
        lines.append(f"journal         {j['records']} records over {j['host_span_s']:.1f} s, "
                     f"{j['disconnects']} disconnects, {j['truncated_bytes']} truncated bytes")
    return "\n".join(lines)
