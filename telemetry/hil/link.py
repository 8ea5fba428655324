"""Byte links to a firmware in the loop, with every byte both ways journalled.

* :class:`ExecLink` starts a host-built firmware on a new pseudo-terminal (its slave path
  substituted for ``{port}`` in the command line) and talks over the master side;
* :class:`SerialLink` opens a serial device with pyserial (a real board);
* :class:`JournalledLink` wraps either: what the twin sends goes into the journal before
  it is written, what it receives goes in as soon as it is read.

One journal holds both directions in the order the bytes passed the twin. So that the
concatenated stream stays a sequence of whole frames (what ``telemetry decode`` and
``telemetry replay`` read), the firmware's bytes are journalled up to the last delimiter
received; a frame still incomplete waits until its delimiter arrives, and is written on
:meth:`JournalledLink.close` whatever happens.
"""

from __future__ import annotations

import contextlib
import os
import select
import shlex
import signal
import subprocess
import time
import tty
from pathlib import Path
from typing import Protocol

from telemetry.journal import JournalWriter

READ_SIZE = 4096


class LinkError(OSError):
    """The link could not be opened (a missing port, a program that cannot start)."""


class Link(Protocol):
    """A bidirectional byte link."""

    def write(self, data: bytes) -> None: ...

    def read(self, timeout: float) -> bytes:
        """Bytes available within ``timeout`` [s] (wall), b"" if none."""
        ...

    def exit_reason(self) -> str | None:
        """Why the other side is gone (a program's exit status), None while it runs."""
        ...

    def close(self) -> None: ...


class ExecLink:
    """A firmware program on a new pseudo-terminal.

    Parameters
    ----------
    command
        The command line, split like a shell would (``shlex``); ``{port}`` in any
        argument is replaced by the pseudo-terminal's path (a command without it is
        refused: the firmware could not find its port).
    log_path
        The program's stdout and stderr go here.
    """

    def __init__(self, command: str, log_path: str | Path) -> None:
        if "{port}" not in command:
            raise LinkError(f"--exec {command!r}: no {{port}} in it, so the firmware "
                            "would not know the pseudo-terminal's path (e.g. "
                            "\"./unicycle_fw {port}\")")
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        tty.setraw(self.master)
        self.path = os.ttyname(self.slave)
        argv = [arg.replace("{port}", self.path) for arg in shlex.split(command)]
        if not argv:
            raise LinkError("--exec: empty command")
        self.argv = argv
        self.log_path = Path(log_path)
        self._log = self.log_path.open("wb")
        try:
            self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._log,
                                         stderr=subprocess.STDOUT)
        except OSError as exc:
            self._close_fds()
            raise LinkError(f"--exec: cannot start {argv[0]}: {exc.strerror or exc}") from None

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            _, ready, _ = select.select([], [self.master], [], 1.0)
            if not ready:
                if self.exit_reason() is not None:
                    return  # nobody reads any more; the caller finds out from exit_reason
                continue
            view = view[os.write(self.master, view):]

    def read(self, timeout: float) -> bytes:
        ready, _, _ = select.select([self.master], [], [], timeout)
        if not ready:
            return b""
        try:
            return os.read(self.master, READ_SIZE)
        except OSError:  # EIO: no process holds the slave open (only on some systems)
            return b""

    def exit_reason(self) -> str | None:
        code = self.proc.poll()
        if code is None:
            return None
        if code < 0:
            return f"killed by signal {signal.Signals(-code).name}"
        return f"exited with status {code}"

    def close(self) -> None:
        """Stop the program (SIGTERM, then SIGKILL after 2 s) and close the terminal."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._close_fds()
        self._log.close()

    def _close_fds(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


class SerialLink:
    """A serial device (a real board), with pyserial; input flushed on open."""

    def __init__(self, port: str, baud: int) -> None:
        import serial

        self.path = port
        try:
            self.ser = serial.Serial(port, baud, timeout=0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"{port}: cannot open: {exc}") from None
        self.ser.reset_input_buffer()

    def write(self, data: bytes) -> None:
        self.ser.write(data)

    def read(self, timeout: float) -> bytes:
        self.ser.timeout = max(timeout, 0.0)
        return self.ser.read(max(1, self.ser.in_waiting))

    def exit_reason(self) -> str | None:
        return None if self.ser.is_open else "port closed"

    def close(self) -> None:
        self.ser.close()


class JournalledLink:
    """A link whose bytes both ways go into a journal (module docstring).

    :meth:`receive` returns the complete frames (delimited pieces, delimiter removed,
    empty idle pieces dropped) read within a timeout; :attr:`arrived` is the wall time
    [s, :func:`wall`] of the read that completed them, taken before they are journalled.
    """

    def __init__(self, link: Link, journal: JournalWriter) -> None:
        self.link = link
        self.journal = journal
        self._tail = b""
        self.bytes_sent = 0
        self.bytes_received = 0
        self.arrived = 0.0

    def send(self, data: bytes) -> None:
        self.journal.data(data)
        self.link.write(data)
        self.bytes_sent += len(data)

    def receive(self, timeout: float) -> list[bytes]:
        chunk = self.link.read(timeout)
        if not chunk:
            return []
        self.arrived = wall()
        self.bytes_received += len(chunk)
        buf = self._tail + chunk
        end = buf.rfind(0) + 1
        if end:
            self.journal.data(buf[:end])
        self._tail = buf[end:]
        return [piece for piece in buf[:end].split(b"\x00")[:-1] if piece]

    def wait_ready(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for a 0x00 from the other side (its "ready");
        bytes before it are journalled and otherwise ignored (a boot banner)."""
        end = wall() + timeout
        while (remaining := end - wall()) > 0:
            chunk = self.link.read(min(remaining, 0.05))
            if not chunk:
                if self.link.exit_reason() is not None:
                    return False
                continue
            self.bytes_received += len(chunk)
            buf = self._tail + chunk
            end_ready = buf.find(0) + 1
            if end_ready:
                self.journal.data(buf[:end_ready])
                self._tail = b""
                rest = buf[end_ready:]
                if rest:  # already more: handled as if just received
                    self._tail = rest
                return True
            self._tail = buf
        return False

    @property
    def pending(self) -> int:
        """Bytes received after the last delimiter (an incomplete frame)."""
        return len(self._tail)

    def close(self, **info: object) -> None:
        """Journal what is left and a ``close`` event, close the link and the journal."""
        try:
            if self._tail:
                self.journal.data(self._tail)
                self._tail = b""
            self.journal.event("close", **info)
        finally:
            try:
                self.link.close()
            finally:
                self.journal.close()


def wall() -> float:
    """The wall clock the links' timing uses [s] (monotonic)."""
    return time.perf_counter()
