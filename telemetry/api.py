"""The telemetry package's front door: open a log, replay it against the twin, fit it.

::

    import telemetry

    log = telemetry.open_log("examples/logs/perturbed-rw-inertia.journal")
    result = telemetry.replay(log, mode="plant")
    print(result.passed, result.metrics["plant.roll.h100ms.fit_pct"].value)
    result.write_report("runs/replay")

Thin layers over :func:`telemetry.replay.api.replay`, :func:`telemetry.replay.logs.load_log`
and :func:`telemetry.fit.fit`: keyword arguments pass through unchanged. The
``telemetry`` commands are thin layers over the same functions. See
``docs/python-api.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from telemetry.fit import FitResult
    from telemetry.replay.logs import ReplayLog
    from telemetry.replay.metrics import Metric
    from telemetry.replay.result import ReplayResult
    from twin.params import Params


def open_log(path: str | Path, columns: str | Path | Any | None = None) -> ReplayLog:
    """Open a log of any kind ``telemetry decode`` reads.

    Parameters
    ----------
    path
        A recorder journal, a raw byte stream, a run-log CSV or Parquet file, or a
        firmware's ``printf`` CSV or a journal of its text lines (with ``columns``).
    columns
        The column map of a text log: a TOML file's path, or a
        :class:`telemetry.csvlog.ColumnMap` (docs/telemetry-format.md).

    Returns
    -------
    telemetry.replay.logs.ReplayLog
        ``.rows`` (the run-log table, named columns), ``.header``, ``.decode`` (frames,
        gaps, rejected frames by reason), ``.host_s`` (receive times, journals only, also
        of text lines), ``.sensors`` (the robot's sensor facts: the map's ``[sensors]``,
        the header's encoder resolution), ``.logged`` (the columns a mapped text log
        carried).

    Raises
    ------
    telemetry.sources.InputError
        A missing or unusable file, or one with no decodable sample (one line).
    """
    from telemetry.replay.logs import load_log

    return load_log(path, columns=columns)


@dataclass(frozen=True)
class Replay:
    """The outcome of :func:`replay`: verdict, metrics by name, the report.

    Attributes
    ----------
    result
        The full :class:`telemetry.replay.result.ReplayResult` (aligned table, lag,
        drift, notes).
    """

    result: ReplayResult

    @property
    def passed(self) -> bool:
        """True when every gated metric passes its threshold (``telemetry replay`` exit 0)."""
        return self.result.passed

    @property
    def metrics(self) -> dict[str, Metric]:
        """Every metric by name (``.value``, ``.unit``, ``.threshold``, ``.passed``)."""
        return {m.name: m for m in self.result.metrics}

    @property
    def failed(self) -> list[Metric]:
        """The metrics that failed their threshold."""
        return self.result.failed

    @property
    def notes(self) -> list[str]:
        """Facts about the run (alignment, what was skipped and why)."""
        return list(self.result.notes)

    @property
    def events(self) -> dict[str, Any]:
        """The log's fall and pushes: ``fell_at_s`` (s or None), ``fall_axis``,
        ``disturbances_s`` (docs/replay.md, *Events*)."""
        return dict(self.result.events)

    def to_json(self) -> dict[str, Any]:
        """What ``telemetry replay --json`` prints."""
        return self.result.to_json()

    def write_report(self, out: str | Path, *, ghost: tuple[float, float] | None = None,
                     params: Params | None = None) -> list[Path]:
        """Write ``report.html``, ``metrics.json`` and the aligned table into folder ``out``
        (created); the paths written. ``ghost=(start, end)`` [s] adds ``ghost.gif``: that
        window animated, the logged robot as a ghost beside the twin of ``params``
        (:func:`telemetry.replay.report.write_ghost`)."""
        from telemetry.replay.report import write_report

        return write_report(self.result, out, ghost=ghost, params=params)

    def watch(self, window: tuple[float, float] | None = None,
              params: Params | None = None, **options: Any) -> int:
        """Watch ``window=(start, end)`` [s] (default: the first 5 s) in PyBullet's
        window (``telemetry replay --gui``; needs a display): the logged robot as a ghost
        beside the twin of ``params``, in real time, looped until ``q``, Ctrl-C or the
        window's close; the number of frames shown. ``options``: ``max_frames``,
        ``on_frame`` (:func:`telemetry.replay.gui.watch`)."""
        from telemetry.replay.gui import watch

        return watch(self.result, window, params, **options)


def _as_log(log: ReplayLog | str | Path) -> ReplayLog:
    return open_log(log) if isinstance(log, (str, Path)) else log


def _as_params(params: Params | str | Path | None) -> Params | None:
    if params is None or not isinstance(params, (str, Path)):
        return params
    from twin.params import load_params

    return load_params(params)


def replay(log: ReplayLog | str | Path, mode: str = "plant",
           params: Params | str | Path | None = None, **options: Any) -> Replay:
    """Replay a log against the twin (``telemetry replay``; docs/replay.md).

    Parameters
    ----------
    log
        An opened log (:func:`open_log`) or a path to open.
    mode
        ``"plant"`` (k-step prediction from the logged state with the logged duties),
        ``"estimator"`` (the logged readings through the twin's estimator and controller)
        or ``"closed-loop"`` (the twin's own loop, compared by statistics).
    params
        The twin's parameters, or a TOML file's path; None: the defaults (Table I).
    **options
        Passed to :func:`telemetry.replay.api.replay` (``thresholds``, ``apply_lag``,
        ``max_windows``, ``controller``, ``start_s``, ``end_s``, ``reference``).

    Raises
    ------
    telemetry.replay.api.ReplayError
        A mode the log cannot support, or parameters the twin cannot build.
    """
    from telemetry.replay.api import replay as run_replay

    return Replay(run_replay(_as_log(log), mode, _as_params(params), **options))


def fit(log: ReplayLog | str | Path, free: Sequence[str] | None = None,
        params: Params | str | Path | None = None, **options: Any) -> FitResult:
    """Fit physical parameters to a log by least squares (``telemetry fit``).

    Parameters
    ----------
    log
        An opened log or a path.
    free
        Dotted parameter names to fit (default :data:`telemetry.fit.DEFAULT_FREE`: the
        reaction wheel's inertia and both motors' friction, or with ``method="balance"``
        the reaction wheel's two; ``telemetry fit --list``).
    params
        Nominal parameters, or a TOML file's path; None: the defaults.
    **options
        Passed to :func:`telemetry.fit.fit` (``method``: ``"auto"``, ``"balance"`` or
        ``"prediction"``; ``windows``, ``horizon_ms``, ``max_nfev``, ``on_evaluation``).

    Returns
    -------
    telemetry.fit.FitResult
        ``.estimates`` (value, standard error, nominal per parameter), ``.params``
        (the fitted parameter set), ``.to_toml()``.
    """
    from telemetry.fit import fit as run_fit

    return run_fit(_as_log(log), _as_params(params), free or None, **options)
