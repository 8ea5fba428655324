"""Argument types and the parser class both command lines (``twin``, ``telemetry``) use:
a number outside its range, or not finite, is one line naming the option, exit 2."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import NoReturn

EXIT_USAGE = 2
"""Exit code of a usage error (bad input)."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr, exit 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE`` (``--help`` shows the usage) and exit 2."""
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def finite_float(text: str) -> float:
    """A finite number (``inf`` and ``nan`` are named as such)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def float_in(low: float, high: float, *, low_inclusive: bool = True,
             unit: str = "") -> Callable[[str], float]:
    """A finite number in ``[low, high]`` (``(low, high]`` with ``low_inclusive=False``)."""
    left = "[" if low_inclusive else "("
    where = f"{left}{low:g}, {high:g}]{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        value = finite_float(text)
        if not ((value >= low if low_inclusive else value > low) and value <= high):
            raise argparse.ArgumentTypeError(f"must be in {where}, got {text}")
        return value

    parse.__name__ = "number"
    return parse


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An integer in ``[low, high]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}], got {text}")
        return value

    parse.__name__ = "integer"
    return parse


def unexpected_error_line(prog: str, exc: BaseException) -> str:
    """The one line an unexpected exception prints: what it was, and how to see more."""
    text = " ".join(str(exc).split())[:300]
    return (f"{prog}: unexpected error: {type(exc).__name__}: {text} (a bug; rerun with "
            f"--debug for the traceback)")

