"""The twin as a CI gate: expectations in scenario files, judged over seeds, reported.

``twin check PATH...`` in library form::

    from twin.check import collect, run_check, write_junit
    from twin.study import make_backend

    cases, skipped = collect(["examples/scenarios"])
    result = run_check(cases, backend=make_backend(workers=2), skipped=skipped)
    write_junit(result, "report.xml")
    assert result.ok

Modules: :mod:`~twin.check.expect` (the ``[expect]`` table and its bounds),
:mod:`~twin.check.suite` (collect, run on the study backends, judge, baseline),
:mod:`~twin.check.report` (text lines, JUnit XML), :mod:`~twin.check.maxpush` (the largest
rejected push by bisection), :mod:`~twin.check.settings` (defaults) and
:mod:`~twin.check.cli` (the command's parser).
"""

import importlib
from typing import Any

_EXPORTS = {
    "Bound": "expect", "ExpectError": "expect", "Expectations": "expect",
    "parse_expect": "expect", "PushCase": "maxpush", "PushSearchError": "maxpush",
    "largest_rejected_push": "maxpush", "format_lines": "report", "junit_tree": "report",
    "write_junit": "report", "CheckCase": "suite", "CheckError": "suite",
    "CheckResult": "suite", "Outcome": "suite", "collect": "suite",
    "read_baseline": "suite", "run_check": "suite",
}
"""Public name -> submodule. Loaded on first use (PEP 562), so that the ``twin`` parser,
which imports :mod:`twin.check.cli`, does not pay for PyBullet and SciPy."""


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"twin.check.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'twin.check' has no attribute {name!r}")


__all__ = [
    "Bound",
    "CheckCase",
    "CheckError",
    "CheckResult",
    "ExpectError",
    "Expectations",
    "Outcome",
    "PushCase",
    "PushSearchError",
    "collect",
    "format_lines",
    "junit_tree",
    "largest_rejected_push",
    "parse_expect",
    "read_baseline",
    "run_check",
    "write_junit",
]
