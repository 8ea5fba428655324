"""Fixtures shared by the test folders."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator

import pytest


@pytest.fixture()
def display() -> Iterator[str]:
    """A virtual X display's name (``:N``) for the duration of a test."""
    read, write = os.pipe()
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0",
                             "800x600x24"], pass_fds=(write,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    try:
        with os.fdopen(read) as fd:
            yield f":{fd.readline().strip()}"
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
