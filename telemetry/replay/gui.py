"""``telemetry replay --gui``: a window of the replay watched in PyBullet's window.

The logged robot at its rebuilt attitude (the aligned table's ``real.*`` state, the one
the replay compares against) stands as a pale ghost beside the twin (``twin.*``): the two
run logs and bodies of ``ghost.gif`` (:func:`telemetry.replay.report.ghost_tables`,
:func:`twin.video.ghost_frames`), played in log time by :func:`twin.gui.play_ghost` with
the log time and both tilts written above them, looped until ``q``, Ctrl-C or the
window's close. Without a window given, the table's first :data:`DEFAULT_SECONDS`.

Imported only for ``--gui``: a replay without it never loads the window's code.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from telemetry.replay.report import GHOST_LABELS, ghost_rows, ghost_tables
from telemetry.replay.result import ReplayResult

if TYPE_CHECKING:
    from twin.gui import GhostWindow
    from twin.params import Params

DEFAULT_SECONDS = 5.0
"""Length of the window watched when none is given [s], from the table's first row."""


def check_display() -> None:
    """Raise :class:`twin.simulation.DisplayError` (one line, suggesting ``ghost.gif``)
    when PyBullet's window cannot open here (:func:`twin.simulation.display_problem`)."""
    from twin.simulation import DisplayError, display_problem

    problem = display_problem()
    if problem is not None:
        raise DisplayError(f"--gui needs a display: {problem}; --ghost START END writes "
                           "the window as ghost.gif in the report instead")


def check_window(result: ReplayResult,
                 window: tuple[float, float] | None = None) -> tuple[float, float]:
    """The window watched: ``window`` (start, end) [s, the table's ``t_s``], or the
    table's first :data:`DEFAULT_SECONDS` when None; checked.

    Raises
    ------
    ValueError
        A window :func:`telemetry.replay.report.ghost_rows` refuses (START not before
        END, fewer than two rows, a replay without both attitudes).
    """
    if window is None:
        start = float(result.table["t_s"][0])
        window = (start, start + DEFAULT_SECONDS)
    ghost_rows(result, window, what="gui")
    return window


def caption(result: ReplayResult, rows: np.ndarray,
            window: tuple[float, float]) -> Callable[[int], list[str]]:
    """The lines above the two robots for row ``i`` of ``rows``: the log time [s] and
    the logged and the twin's roll and pitch [deg] ("no state" where the twin has none:
    between plant mode's windows)."""
    from twin.gui import tilt_text

    t = result.table

    def lines(i: int) -> list[str]:
        row = rows[i]
        return [f"log time {t['t_s'][row]:.2f} s (window {window[0]:g}-{window[1]:g} s)",
                tilt_text("log", float(t["real.roll"][row]), float(t["real.pitch"][row])),
                tilt_text("twin", float(t["twin.roll"][row]), float(t["twin.pitch"][row])),
                "q: quit"]

    return lines


def watch(result: ReplayResult, window: tuple[float, float] | None = None,
          params: Params | None = None, *, max_frames: int | None = None,
          on_frame: Callable[[int, GhostWindow], Any] | None = None) -> int:
    """Play ``window`` (start, end) [s, the table's ``t_s``; default :func:`check_window`]
    of the replay in PyBullet's window: the logged robot as a ghost beside the twin of
    ``params`` (default Table I), in real time, looped until ``q``, Ctrl-C, the
    window's close or ``max_frames`` frames; the number of frames shown.

    ``on_frame(row, window)`` is called after each frame is posed, ``row`` the aligned
    table's row shown, ``window`` the :class:`twin.gui.GhostWindow` (its ``sim``, and
    the ``ghost`` and ``robot`` body ids).

    Raises
    ------
    ValueError
        A window :func:`telemetry.replay.report.ghost_rows` refuses.
    twin.simulation.DisplayError
        No display to open the window on (:func:`check_display`).
    """
    from twin.gui import play_ghost
    from twin.params import Params

    window = check_window(result, window)
    rows = ghost_rows(result, window, what="gui")
    check_display()
    report_frame = None
    if on_frame is not None:
        def report_frame(i: int, shown: GhostWindow) -> None:
            on_frame(int(rows[i]), shown)

    return play_ghost(*ghost_tables(result, rows), params or Params(), labels=GHOST_LABELS,
                      caption=caption(result, rows, window), max_frames=max_frames,
                      on_frame=report_frame)
