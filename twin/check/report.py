"""A check's results for people (one line per expectation) and for CI systems (JUnit XML).

JUnit XML as CI systems read it (GitLab, Jenkins, GitHub test-report actions, Azure)::

    <testsuites name="twin check" tests="N" failures="F" errors="E" time="S">
      <testsuite name="SCENARIO" tests="n" failures="f" errors="e" skipped="0" time="s"
                 timestamp="2026-01-31T12:00:00" hostname="HOST">
        <properties><property name="file" value="PATH"/> ...</properties>
        <testcase classname="twin.check.SCENARIO" name="METRIC BOUND" file="PATH">
          <failure type="bound" message="MEASURED NOT BOUND (...)">per-seed values</failure>
        </testcase>
      </testsuite>
    </testsuites>

One test case per scenario × expectation; a broken bound or a regression is a
``<failure>`` (``type`` ``bound`` or ``regression``), a bound broken because runs raised is
an ``<error>``. A suite's ``time`` is the wall time of the scenario's runs [s], shared
evenly among its test cases (the runs serve all of its bounds at once).
"""

from __future__ import annotations

import socket
import xml.etree.ElementTree as ET
from pathlib import Path

from twin.check.suite import CheckResult, Outcome

_STATUS = {"pass": "PASS", "fail": "FAIL", "regression": "WORSE", "error": "ERROR"}


def outcome_line(o: Outcome) -> str:
    """``PASS  scenario  metric: measured bound (seeds)``."""
    return f"{_STATUS[o.status]:5s} {o.scenario}  {o.bound.metric}: {o.message()}"


def format_lines(result: CheckResult) -> list[str]:
    """One line per expectation, files without expectations, and a verdict line."""
    lines = [outcome_line(o) for o in result.outcomes]
    lines += [f"SKIP  {p}: no [expect] bounds" for p in result.skipped]
    bad = sum(not o.ok for o in result.outcomes)
    lines.append(
        f"{'ok' if result.ok else 'FAILED'}: {len(result.outcomes) - bad}/"
        f"{_count(len(result.outcomes), 'expectation')} hold in "
        f"{_count(len(result.cases), 'scenario')} ({_count(len(result.records), 'run')}, "
        f"{result.failed_runs} failed, {result.seconds:.1f} s)")
    return lines


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _details(o: Outcome) -> str:
    values = ", ".join(f"seed {s}: {v:.6g}" for s, v in zip(o.seeds, o.values, strict=True))
    lines = [f"{o.bound.metric} {o.bound.describe()}, fraction {o.bound.fraction:g}",
             values]
    lines += [f"run failed: {e}" for e in o.errors]
    return "\n".join(lines)


def junit_tree(result: CheckResult) -> ET.ElementTree:
    """The JUnit XML document of a check (see the module docstring)."""
    host = socket.gethostname()
    walls: dict[str, float] = {}
    for r in result.records:
        walls[r["scenario"]] = walls.get(r["scenario"], 0.0) + r["wall_s"]
    root = ET.Element("testsuites", {
        "name": "twin check", "tests": str(len(result.outcomes)),
        "failures": str(sum(o.status in ("fail", "regression") for o in result.outcomes)),
        "errors": str(sum(o.status == "error" for o in result.outcomes)),
        "time": f"{result.seconds:.3f}"})
    for case in result.cases:
        name = case.scenario.name
        mine = [o for o in result.outcomes if o.scenario == name]
        suite = ET.SubElement(root, "testsuite", {
            "name": name, "tests": str(len(mine)),
            "failures": str(sum(o.status in ("fail", "regression") for o in mine)),
            "errors": str(sum(o.status == "error" for o in mine)), "skipped": "0",
            "time": f"{walls.get(name, 0.0):.3f}", "timestamp": result.started,
            "hostname": host})
        props = ET.SubElement(suite, "properties")
        for key, value in (("file", str(case.path)), ("controller", case.controller),
                           ("sensors", case.sensors), ("seconds", f"{case.seconds:g}"),
                           ("seeds", " ".join(map(str, case.expect.seeds)))):
            ET.SubElement(props, "property", {"name": key, "value": value})
        per_case = walls.get(name, 0.0) / max(len(mine), 1)
        for o in mine:
            tc = ET.SubElement(suite, "testcase", {
                "classname": f"twin.check.{name}",
                "name": f"{o.bound.metric} {o.bound.describe()}",
                "file": str(case.path), "time": f"{per_case:.3f}"})
            if o.status in ("fail", "regression"):
                kind = "bound" if o.status == "fail" else "regression"
                ET.SubElement(tc, "failure", {"type": kind, "message": o.message()}
                              ).text = _details(o)
            elif o.status == "error":
                ET.SubElement(tc, "error", {"type": "simulation", "message": o.message()}
                              ).text = _details(o)
    ET.indent(root)
    return ET.ElementTree(root)


def write_junit(result: CheckResult, path: str | Path) -> Path:
    """Write the JUnit XML of a check to ``path`` (folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    junit_tree(result).write(path, encoding="utf-8", xml_declaration=True)
    return path
