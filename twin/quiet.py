"""Silence PyBullet's C-level chatter ("argv[0]=", "pybullet build time: ...").

PyBullet prints with C ``printf`` on import and on connect (to stdout and stderr), which
would corrupt the one-JSON-object output of ``--json`` commands and clutter every run.
This redirects file descriptors 1 and 2 for the duration of the block and flushes C's
buffers before restoring them.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def c_output_silenced() -> Iterator[None]:
    """Send everything written to fd 1 and fd 2 inside the block to /dev/null."""
    try:
        libc = ctypes.CDLL(None)
    except OSError:  # pragma: no cover - platforms without a C library handle
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    try:
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])
        os.close(devnull)
