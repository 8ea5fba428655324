"""Telemetry for the unicycle: wire format, serial recording, decoding, replay against the twin.

The names a user starts from (``docs/python-api.md``)::

    import telemetry

    log = telemetry.open_log("examples/logs/perturbed-rw-inertia.journal")
    result = telemetry.replay(log, mode="plant")
    result.write_report("runs/replay")

``open_log(path, columns=None)`` opens any log ``telemetry decode`` reads;
``replay(log, mode, params, ...)`` returns a :class:`~telemetry.api.Replay` (``.passed``,
``.metrics``, ``.write_report(dir)``); ``fit(log, free, params, ...)`` returns a
:class:`~telemetry.fit.FitResult`; ``draft_column_map(path)`` drafts a printf-CSV log's
column map (:class:`~telemetry.mapdraft.ColumnMapDraft`, ``.to_toml()``).
``telemetry.replay`` and ``telemetry.fit`` are also the modules of those names
(``telemetry/frontdoor.py``). Everything loads on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "open_log": "telemetry.api",
    "Replay": "telemetry.api",
    "draft_column_map": "telemetry.mapdraft",
    "InputError": "telemetry.sources",
    "ReplayError": "telemetry.replay.api",
    "FitError": "telemetry.fit",
}
_CALLABLE_MODULES = ("replay", "fit")

__all__ = sorted([*_EXPORTS, *_CALLABLE_MODULES])


def __getattr__(name: str) -> Any:
    if name in _CALLABLE_MODULES:
        return importlib.import_module(f"telemetry.{name}")
    if name not in _EXPORTS:
        raise AttributeError(f"module 'telemetry' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return __all__
