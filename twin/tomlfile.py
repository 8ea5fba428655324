"""Reading a user's TOML file (parameters, scenarios, study specs, thresholds, column maps).

One place decides what a bad file looks like to the user: one line naming the file and
what is wrong, raised as the caller's own error type.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: str | Path, what: str, error: type[Exception]) -> dict[str, Any]:
    """The parsed TOML table of ``path``; ``what`` names the file's role in messages.

    Raises
    ------
    error
        The file cannot be read, is not UTF-8 text, or is not valid TOML.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: {what} is not UTF-8 text") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
