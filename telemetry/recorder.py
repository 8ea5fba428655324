"""Loss-free serial recorder: every received byte goes to the journal before anything else.

:func:`record` opens a port with pyserial (a device path or any pyserial URL such as
``loop://``), appends each chunk it reads with its host receive time to a
:class:`telemetry.journal.JournalWriter` (flushed at least every 0.5 s), and only then
feeds a count-only :class:`telemetry.decoder.StreamDecoder` and a
:class:`telemetry.textlog.LineCounter` for the live status: a stream of frames shows frames
and errors, a text stream (a firmware printing CSV lines) lines and bad lines. When the
port goes away it writes a ``disconnect`` event, retries opening it every
``retry_s`` seconds and writes ``reconnect`` when it is back. It returns when ``seconds``
have passed or ``stop()`` returns True; a KeyboardInterrupt in the caller's thread ends it
the same way (the journal is flushed and closed in a ``finally``). ``on_status`` gets the
figures every ``status_s`` seconds and once more at the end.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from telemetry.decoder import StreamDecoder
from telemetry.journal import JournalWriter
from telemetry.textlog import LineCounter


class PortError(OSError):
    """The port could not be opened at the start of a recording."""


@dataclass
class RecordStatus:
    """Live figures of a recording."""

    elapsed_s: float = 0.0
    bytes: int = 0
    frames: int = 0
    errors: int = 0
    dropped_frames: int = 0
    disconnects: int = 0
    connected: bool = False
    rate_bps: float = 0.0
    """Received bytes per second over the last status interval."""
    text: bool = False
    """No frame and no 0x00 byte so far, only lines: a firmware printing text."""
    lines: int = 0
    bad_lines: int = 0

    def line(self) -> str:
        """One status line, e.g. for stderr."""
        link = "up" if self.connected else "DOWN"
        if self.text:
            counts = f"{self.lines:>8d} lines  {self.bad_lines} bad lines"
        else:
            counts = (f"{self.frames:>8d} frames  {self.errors} errors  "
                      f"{self.dropped_frames} lost")
        return (
            f"{self.elapsed_s:7.1f} s  {self.bytes:>10d} B  {counts}  "
            f"{self.rate_bps / 1000:6.1f} kB/s  link {link}  ({self.disconnects} disconnects)"
        )


def _open(port: str, baud: int, timeout: float) -> Any:
    import serial

    return serial.serial_for_url(port, baudrate=baud, timeout=timeout)


def record(
    port: str,
    baud: int,
    out: str | Path,
    *,
    seconds: float | None = None,
    stop: Callable[[], bool] | None = None,
    on_status: Callable[[RecordStatus], None] | None = None,
    status_s: float = 0.5,
    flush_s: float = 0.5,
    retry_s: float = 0.5,
    read_timeout: float = 0.05,
) -> RecordStatus:
    """Record ``port`` into the journal ``out`` (appending if it exists).

    Raises
    ------
    PortError
        The port cannot be opened at the start (nothing is recorded, no file is made).
    """
    import serial

    try:
        ser = _open(port, baud, read_timeout)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise PortError(f"{port}: cannot open: {exc}") from None
    status = RecordStatus(connected=True)
    dec = StreamDecoder(keep_rows=False)
    text = LineCounter()
    t0 = time.monotonic()
    end = t0 + seconds if seconds is not None else float("inf")
    next_status = t0 + status_s
    bytes_at_status = 0
    with JournalWriter(out, flush_s=flush_s) as journal:
        journal.event("open", port=port, baud=baud)
        try:
            while time.monotonic() < end and not (stop is not None and stop()):
                if ser is None:
                    try:
                        ser = _open(port, baud, read_timeout)
                    except (serial.SerialException, OSError, ValueError):
                        time.sleep(min(retry_s, max(0.0, end - time.monotonic())))
                    else:
                        journal.event("reconnect", port=port)
                        status.connected = True
                else:
                    try:
                        chunk = ser.read(max(1, ser.in_waiting))
                    except (serial.SerialException, OSError) as exc:
                        journal.event("disconnect", port=port, error=str(exc))
                        dec.break_stream()
                        status.disconnects += 1
                        status.connected = False
                        _close_quietly(ser)
                        ser = None
                        continue
                    if chunk:
                        journal.data(chunk)
                        dec.feed(chunk)
                        text.feed(chunk)
                    else:
                        journal.maybe_flush()
                now = time.monotonic()
                if now >= next_status:
                    _update(status, dec, text, now - t0)
                    span = now - next_status + status_s
                    status.rate_bps = (status.bytes - bytes_at_status) / span
                    bytes_at_status = status.bytes
                    next_status = now + status_s
                    if on_status is not None:
                        on_status(status)
        finally:
            if ser is not None:
                _close_quietly(ser)
            journal.event("close", port=port)
            dec.finish()
            _update(status, dec, text, time.monotonic() - t0)
            if on_status is not None:  # the final figures, also when interrupted
                on_status(status)
    return status


def _update(status: RecordStatus, dec: StreamDecoder, text: LineCounter,
            elapsed: float) -> None:
    status.elapsed_s = elapsed
    status.text = dec.stats.frames == 0 and text.looks_like_text
    status.lines = text.lines
    status.bad_lines = text.bad_lines
    status.bytes = dec.stats.bytes
    status.frames = dec.stats.frames
    status.errors = dec.stats.rejected
    status.dropped_frames = dec.stats.dropped_frames


def _close_quietly(ser: Any) -> None:
    with contextlib.suppress(Exception):  # a vanished device may fail in any way
        ser.close()


def list_ports() -> list[dict[str, str]]:
    """Serial ports pyserial can see: device, description, hardware id."""
    from serial.tools import list_ports as lp

    return [
        {"device": p.device, "description": p.description or "", "hwid": p.hwid or ""}
        for p in sorted(lp.comports(), key=lambda p: p.device)
    ]
