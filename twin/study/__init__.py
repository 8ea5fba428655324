"""What-if studies: sweeps and Monte Carlo over any parameter, on processes or Dask.

``twin study SPEC.toml --out DIR`` in library form::

    from twin.study import load_spec, make_backend, run_study

    spec = load_spec("examples/studies/lpf_cutoff.toml")
    result = run_study(spec, "runs/lpf", backend=make_backend(workers=2))

Modules: :mod:`~twin.study.spec` (TOML spec, points, runs), :mod:`~twin.study.execute`
(one run, failures captured), :mod:`~twin.study.runmetrics` (figures of a run),
:mod:`~twin.study.backends` (inline, process pool, Dask), :mod:`~twin.study.journal`
(resumable per-run records), :mod:`~twin.study.tables` (run and point tables),
:mod:`~twin.study.stats` (Wilson interval), :mod:`~twin.study.plots`,
:mod:`~twin.study.progress` and :mod:`~twin.study.runner` (the whole study).
"""

from twin.study.backends import BackendError, make_backend
from twin.study.journal import JournalError
from twin.study.runner import StudyResult, run_study
from twin.study.spec import Spec, SpecError, load_spec, parse_spec

__all__ = [
    "BackendError",
    "JournalError",
    "Spec",
    "SpecError",
    "StudyResult",
    "load_spec",
    "make_backend",
    "parse_spec",
    "run_study",
]
