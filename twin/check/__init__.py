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
rejected push by bisection) and :mod:`~twin.check.cli` (the command's parser).
"""

from twin.check.expect import Bound, Expectations, ExpectError, parse_expect
from twin.check.maxpush import PushCase, PushSearchError, largest_rejected_push
from twin.check.report import format_lines, junit_tree, write_junit
from twin.check.suite import (
    CheckCase,
    CheckError,
    CheckResult,
    Outcome,
    collect,
    read_baseline,
    run_check,
)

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
