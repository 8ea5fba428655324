"""Progress bars for the commands (tqdm on stderr): the only place the CLIs make one.

Library functions never draw: they take a callback (``on_row``, ``on_rows``,
``on_evaluation``, a study's progress sink) and a command turns it into a bar here. A
bar is drawn only when stderr is a terminal (tqdm's ``disable=None``), so pipes, files
and CI logs stay clean, and never when the command's ``--no-progress`` is given.
"""

from __future__ import annotations

import sys
from typing import Any


def progress_bar(total: float | None = None, *, desc: str, unit: str, enabled: bool = True,
                 initial: float = 0, **kwargs: Any) -> Any:
    """A ``tqdm`` bar on stderr, disabled when ``enabled`` is false or stderr is no terminal.

    Parameters
    ----------
    total
        Expected count (None: a counter with a rate, no ETA).
    desc, unit
        Label and unit of the count (``"simulate"``, ``"step"``).
    enabled
        False for ``--no-progress``.
    initial
        Count already done (a resumed study).
    """
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, initial=initial, file=sys.stderr,
                disable=None if enabled else True, dynamic_ncols=True, **kwargs)
