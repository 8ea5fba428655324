"""The robot emulator: run-log rows in, the byte stream the firmware would send out.

Three layers, each replaceable:

1. :func:`firmware_frames` is the firmware's telemetry task: one sample frame per control
   step, a header frame at start and every ``header_every`` samples, a leading 0x00, and a
   UART model at the baud rate (8N1 by default) with a bounded TX buffer. A frame that does
   not fit the buffer is dropped and counted in ``tx_drops`` but still uses a seq number,
   exactly as the firmware is specified to do (docs/telemetry-format.md).
2. :func:`inject_faults` damages the stream on the "cable": flipped bits, lost bytes and
   disconnects, drawn from its own ``np.random.Generator``.
3. Sinks deliver the bytes: :class:`FileSink` as fast as possible, :class:`PtySink` and
   :class:`SerialSink` paced in real time (or faster, ``speed``) by :func:`play`.

Same rows, options and seed give identical bytes.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import termios
import time
import tty
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Protocol

import numpy as np

from telemetry import wire


@dataclass(frozen=True)
class Link:
    """The serial link as the firmware sees it.

    Attributes
    ----------
    baud
        Line rate [bit/s].
    bits_per_byte
        Bits on the line per byte: 10 for 8N1.
    tx_buffer
        Firmware UART transmit buffer [bytes].
    header_every
        Sample frames between header frames.
    """

    baud: int = 115200
    bits_per_byte: int = 10
    tx_buffer: int = 1024
    header_every: int = 100

    @property
    def byte_rate(self) -> float:
        """Bytes per second the line carries."""
        return self.baud / self.bits_per_byte


@dataclass(frozen=True)
class Faults:
    """Damage to inject between the firmware and the receiver.

    Attributes
    ----------
    corrupt_rate
        Probability per byte that one of its bits (uniformly chosen) flips.
    drop_rate
        Probability per byte that it is lost.
    disconnect_every_s
        Mean time between disconnects [s of stream time], exponentially distributed;
        0 disables them.
    disconnect_s
        Length of each disconnect [s]: every byte due in it is lost, and a pseudo-terminal
        is closed and reopened (the link path then points to the new one).
    """

    corrupt_rate: float = 0.0
    drop_rate: float = 0.0
    disconnect_every_s: float = 0.0
    disconnect_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("corrupt_rate", "drop_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        if self.disconnect_every_s < 0 or self.disconnect_s <= 0:
            raise ValueError("disconnect_every_s must be >= 0 and disconnect_s > 0")

    @property
    def any(self) -> bool:
        return bool(self.corrupt_rate or self.drop_rate or self.disconnect_every_s)


@dataclass
class Chunk:
    """Bytes due on the line at stream time ``t`` [s]; ``disconnect`` > 0 marks a gap."""

    t: float
    data: bytes
    disconnect: float = 0.0


@dataclass
class FirmwareStats:
    samples: int = 0
    headers: int = 0
    tx_drops: int = 0
    bytes: int = 0


def firmware_frames(
    rows: Iterable[np.void | np.ndarray],
    header: wire.HeaderInfo,
    link: Link = Link(),
    stats: FirmwareStats | None = None,
) -> Iterator[Chunk]:
    """The frames the firmware puts on the line, each with the time it starts [s].

    ``tx_drops`` and ``seq`` of the rows are replaced by the firmware's own counters
    (seq counts every frame built, headers and dropped frames included).
    """
    st = stats if stats is not None else FirmwareStats()
    seq = 0
    free_at = 0.0  # when the UART finishes what is queued [s]
    started = False
    for row in rows:
        t_us = int(row["t_us"])
        t = t_us * 1e-6
        out: list[bytes] = []
        if not started:
            out.append(b"\x00")  # a boot delimiter: the next byte starts a frame
            started = True
        if st.samples % link.header_every == 0:
            out.append(wire.encode_header(header, seq, t_us))
            seq += 1
            st.headers += 1
        rec = np.array(row, dtype=row.dtype).reshape(1)
        rec["tx_drops"] = st.tx_drops
        out.append(wire.encode_sample(rec, seq))
        seq += 1
        st.samples += 1
        for data in out:
            backlog = max(0.0, free_at - t) * link.byte_rate
            if backlog + len(data) > link.tx_buffer:
                st.tx_drops += 1
                continue
            start = max(t, free_at)
            free_at = start + len(data) / link.byte_rate
            st.bytes += len(data)
            yield Chunk(start, data)


def inject_faults(chunks: Iterable[Chunk], faults: Faults, rng: np.random.Generator) -> Iterator[
    Chunk
]:
    """Damage a chunk stream: bit flips, lost bytes, disconnects (see :class:`Faults`).

    A disconnect cuts the chunk it falls in at a random byte, yields a ``Chunk`` with
    ``disconnect`` set to its length, and loses every chunk due before it ends.
    """
    if not faults.any:
        yield from chunks
        return
    next_cut = (
        rng.exponential(faults.disconnect_every_s) if faults.disconnect_every_s else np.inf
    )
    resume = -np.inf
    for ch in chunks:
        if ch.t < resume:
            continue
        data = np.frombuffer(ch.data, dtype=np.uint8)
        if ch.t >= next_cut:
            keep = int(rng.integers(0, len(data) + 1))
            if keep:
                yield Chunk(ch.t, data[:keep].tobytes())
            yield Chunk(ch.t, b"", disconnect=faults.disconnect_s)
            resume = ch.t + faults.disconnect_s
            next_cut = resume + rng.exponential(faults.disconnect_every_s)
            continue
        if faults.corrupt_rate:
            hit = rng.random(len(data)) < faults.corrupt_rate
            if hit.any():
                data = data.copy()
                bits = rng.integers(0, 8, int(hit.sum()))
                data[hit] ^= (1 << bits).astype(np.uint8)
        if faults.drop_rate:
            data = data[rng.random(len(data)) >= faults.drop_rate]
        if len(data):
            yield Chunk(ch.t, data.tobytes())


class Sink(Protocol):
    """Where the emulated robot's bytes go."""

    paced: bool

    def write(self, data: bytes) -> None: ...
    def disconnect(self, seconds: float) -> None: ...
    def close(self) -> None: ...


class FileSink:
    """Write the byte stream to a file as fast as possible; disconnects only lose bytes."""

    paced = False

    def __init__(self, path: str | Path) -> None:
        self._fh: BinaryIO = Path(path).open("wb")  # noqa: SIM115 - closed by close()

    def write(self, data: bytes) -> None:
        self._fh.write(data)

    def disconnect(self, seconds: float) -> None:
        del seconds

    def close(self) -> None:
        self._fh.close()


class PtySink:
    """A pseudo-terminal pair: the emulator writes the master, a recorder opens ``path``.

    The slave side is put in raw mode and kept open here, so bytes written before a reader
    opens it wait in the kernel buffer (writes block when it is full). A disconnect closes
    both sides and opens a new pair; ``link``, if given, is a symlink kept pointing at the
    current slave so a recorder can reopen the same name.
    """

    paced = True

    def __init__(self, link: str | Path | None = None,
                 on_open: Callable[[str], None] | None = None) -> None:
        self.link = Path(link) if link is not None else None
        self.on_open = on_open
        self._open()

    def _open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self.path)
            os.replace(tmp, self.link)
        if self.on_open is not None:
            self.on_open(self.path)

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self.master, view)
            view = view[n:]

    def pending(self) -> int:
        """Bytes written but not yet read by the other side."""
        buf = fcntl.ioctl(self.slave, termios.FIONREAD, b"\0\0\0\0")
        return int.from_bytes(buf, "little")

    def drain(self, timeout: float = 2.0) -> None:
        """Wait until the reader has taken every byte, at most ``timeout`` [s].

        The kernel moves bytes from the master to the slave's queue asynchronously, so an
        empty queue counts only when it is seen empty twice, 20 ms apart.
        """
        end = time.monotonic() + timeout
        empty_seen = 0
        while empty_seen < 2 and time.monotonic() < end:
            time.sleep(0.02)
            empty_seen = empty_seen + 1 if self.pending() == 0 else 0

    def _close_fds(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def disconnect(self, seconds: float) -> None:
        self._close_fds()
        time.sleep(seconds)
        self._open()

    def close(self) -> None:
        self.drain()
        self._close_fds()
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()


class SerialSink:
    """A real serial device opened with pyserial (the hardware paces the bytes)."""

    paced = True

    def __init__(self, port: str, baud: int) -> None:
        import serial

        self._ser: Any = serial.serial_for_url(port, baudrate=baud, timeout=1.0)

    def write(self, data: bytes) -> None:
        self._ser.write(data)

    def disconnect(self, seconds: float) -> None:
        time.sleep(seconds)

    def close(self) -> None:
        self._ser.flush()
        self._ser.close()


@dataclass
class PlayStats:
    bytes: int = 0
    chunks: int = 0
    disconnects: int = 0
    wall_s: float = 0.0


def play(
    chunks: Iterable[Chunk],
    sink: Sink,
    *,
    speed: float = 1.0,
    byte_rate: float | None = None,
    stop: Callable[[], bool] | None = None,
) -> PlayStats:
    """Deliver chunks to a sink, paced if the sink is.

    Parameters
    ----------
    speed
        Stream time per wall time: 1 is real time, 0 ignores the stream times and sends
        as fast as ``byte_rate`` allows.
    byte_rate
        Line rate [bytes/s] the wall-clock pacing never exceeds (the baud / 10).
    stop
        Polled between chunks; returning True ends the stream early.
    """
    st = PlayStats()
    t0 = time.monotonic()
    line_free = 0.0
    offset = 0.0  # wall seconds spent in disconnects
    for ch in chunks:
        if stop is not None and stop():
            break
        if ch.disconnect:
            sink.disconnect(ch.disconnect)
            st.disconnects += 1
            offset += ch.disconnect
            continue
        if sink.paced:
            due = ch.t / speed + offset if speed > 0 else 0.0
            due = max(due, line_free)
            wait = t0 + due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            line_free = due + (len(ch.data) / byte_rate if byte_rate else 0.0)
        sink.write(ch.data)
        st.bytes += len(ch.data)
        st.chunks += 1
    st.wall_s = time.monotonic() - t0
    return st


def calibration_params(level_offset: Any, gyro_offset: Any) -> dict[str, float]:
    """Header parameters (:data:`telemetry.wire.CALIBRATION_KEYS`) for a level calibration:
    accelerometer (roll, pitch) upright [rad] and gyro (x, y) zero-rate offsets [rad/s]."""
    values = [*np.asarray(level_offset, dtype=float).reshape(2),
              *np.asarray(gyro_offset, dtype=float).reshape(2)]
    return dict(zip(wire.CALIBRATION_KEYS, map(float, values), strict=True))


def header_from_twin(params: Any = None, calibration: Any = None) -> wire.HeaderInfo:
    """The header the emulated firmware sends: the twin's control period, LQR gain,
    sensor scales and (when given) its level calibration.

    ``params`` is a ``twin.params.Params`` (default: the paper's). The gain is the one the
    twin's controller uses (``twin.controllers.lqr_gain``). Parameters: ``acc_lsb_g`` [counts/g],
    ``gyro_lsb_dps`` [counts/(deg/s)], ``enc_cpr_rw``, ``enc_cpr_whl`` [counts/rev].
    ``calibration``, a ``(level_offset, gyro_offset)`` pair (what
    :meth:`twin.estimator.Estimator.calibration` returns), adds the level calibration
    parameters (:func:`calibration_params`).
    """
    import math

    from telemetry import synthetic
    from twin.controllers import lqr_gain
    from twin.params import Params

    p = params if params is not None else Params()
    values = {"acc_lsb_g": synthetic.ACC_LSB_PER_G, "gyro_lsb_dps": synthetic.GYRO_LSB_PER_DPS}
    imu = getattr(p, "imu", None)
    if imu is not None:
        g = p.robot.gravity
        values = {"acc_lsb_g": imu.accel_lsb_per_m_s2(g) * g,
                  "gyro_lsb_dps": imu.gyro_lsb_per_rad_s * math.pi / 180.0}
    enc = getattr(p, "encoders", None)
    if enc is not None:
        values["enc_cpr_rw"] = float(enc.rw_counts_per_rev)
        values["enc_cpr_whl"] = float(enc.wheel_counts_per_rev)
    if calibration is not None:
        values.update(calibration_params(*calibration))
    return wire.HeaderInfo(
        control_dt_us=int(p.timing.control_dt_us),
        firmware="twin-emulator",
        gains=np.asarray(lqr_gain(p), dtype=float).reshape(2, 6),
        params=values,
    )


def emulate(
    rows: Iterable[np.void | np.ndarray],
    sink: Sink,
    *,
    header: wire.HeaderInfo | None = None,
    link: Link = Link(),
    faults: Faults = Faults(),
    seed: int = 0,
    speed: float = 1.0,
    stop: Callable[[], bool] | None = None,
    start_delay: float = 0.0,
) -> tuple[FirmwareStats, PlayStats]:
    """Stream rows as the robot would: frames, faults, pacing. Closes the sink.

    ``start_delay`` [s] waits before the first byte, e.g. for a recorder to open a pty:
    opening a serial port flushes its input, so bytes sent earlier are lost, as they
    would be on a real port. The fault generator is
    ``np.random.default_rng([seed, 0xFA017])``, a stream of its own, so the twin's
    generators seeded with ``seed`` are not disturbed.
    """
    fw = FirmwareStats()
    rng = np.random.default_rng([seed, 0xFA017])
    chunks = inject_faults(
        firmware_frames(rows, header or wire.HeaderInfo(), link, fw), faults, rng
    )
    try:
        time.sleep(start_delay)
        ps = play(chunks, sink, speed=speed, byte_rate=link.byte_rate, stop=stop)
    finally:
        sink.close()
    return fw, ps
