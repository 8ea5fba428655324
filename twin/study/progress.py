"""A study's progress on stderr: a tqdm bar behind :class:`twin.study.runner.ProgressSink`.

The bar counts finished runs (resumed ones start it, and tqdm's rate and ETA count only
the runs done now) and shows how many failed. Drawn only on a terminal
(:func:`twin.progressbar.progress_bar`).
"""

from __future__ import annotations

from typing import Any

from twin.progressbar import progress_bar


class StudyProgress:
    """Progress of a study: ``start(total, done)``, ``update(record)``, ``close()``.

    Parameters
    ----------
    enabled
        False draws nothing (``--no-progress``).
    label
        The bar's name: ``study``, or ``check`` for :mod:`twin.check`.
    """

    def __init__(self, enabled: bool = True, label: str = "study") -> None:
        self.enabled = enabled
        self.label = label
        self.failed = 0
        self._bar: Any = None

    def start(self, total: int, done: int = 0) -> None:
        """Begin with ``done`` of ``total`` runs already finished (resumed)."""
        self._bar = progress_bar(total, desc=self.label, unit="run", initial=done,
                                 enabled=self.enabled)

    def update(self, record: dict[str, Any]) -> None:
        """Count one finished run."""
        if record.get("status") == "failed":
            self.failed += 1
            self._bar.set_postfix(failed=self.failed, refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        """End the bar's line."""
        if self._bar is not None:
            self._bar.close()
