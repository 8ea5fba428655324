"""The firmware as the controller of the twin's closed loop.

:class:`FirmwareInLoop` is a :class:`twin.loop.ReadingObserver`: the loop hands it every
raw reading it takes (level jig, hold, run), it sends each as a sensor frame and waits
for the command that answers it; called as the controller, it returns that command's
duties. The twin's own estimate, which the loop passes in, only serves the comparison
with the Python controller (:attr:`FirmwareInLoop.shadow_duties`).

Timing (docs/hil.md):

* ``lockstep``: simulated time stops until the command for the current frame has
  arrived; a wait is bounded by ``timeout_s`` of wall time (the only wall-clock rule:
  it catches a firmware that stopped answering, and does not depend on how fast it is).
* ``realtime``: frame k leaves at ``k`` control periods after the first; its command
  must arrive before the next frame is due. A missing command is counted and the last
  one held for ``hold_periods`` periods; one more miss switches the motors off and ends
  the run (fail safe). Commands for an earlier frame are counted ``late`` and dropped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from telemetry import wire
from telemetry.hil.link import JournalledLink, wall
from telemetry.hil.protocol import (
    ProtocolError,
    boot_frames,
    header_frame,
    parse_firmware_frame,
    sensor_frame,
)
from twin.controllers import StateFeedback, lqr_gain
from twin.params import Params
from twin.sensing import Reading

MODES: tuple[str, ...] = ("lockstep", "realtime")
READY_TIMEOUT_S = 10.0
"""Shortest wait for a program's ready byte [s, wall]: its start-up (an interpreter
loading its libraries on a busy machine) can take seconds; ``timeout_s`` is used if longer."""
_HALF = 1 << 31


class FirmwareFault(RuntimeError):
    """The firmware crashed, stopped answering, or sent something it must not."""


@dataclass
class HilStats:
    """Counts of one run in the loop (the ``"hil"`` object of the JSON summary).

    ``frames``: sensor frames sent; ``commands``: commands accepted (one per answered
    frame); ``late``: commands for an earlier frame (dropped); ``missing``: frames whose
    command did not arrive in time (real time) or at all (the frame a run ended on);
    ``latencies_s``: wall time from sending a frame to receiving its command [s].
    """

    mode: str
    frames: int = 0
    commands: int = 0
    late: int = 0
    missing: int = 0
    latencies_s: list[float] = field(default_factory=list)

    def latency_ms(self) -> dict[str, float | None]:
        """p50, p99 and max round-trip latency [ms] (None without any command)."""
        if not self.latencies_s:
            return {"p50": None, "p99": None, "max": None}
        ms = np.asarray(self.latencies_s) * 1e3
        return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)),
                "max": float(ms.max())}

    def to_json(self) -> dict[str, Any]:
        return {"mode": self.mode, "frames": self.frames, "commands": self.commands,
                "late": self.late, "missing": self.missing, "latency_ms": self.latency_ms()}


class FirmwareInLoop:
    """A firmware behind a journalled link, as the twin's controller (module docstring).

    Parameters
    ----------
    link
        The journalled link to the firmware.
    params
        The run's parameters: the header sent at start comes from them
        (:func:`telemetry.hil.protocol.firmware_header`), and so does the control period.
    mode
        ``"lockstep"`` or ``"realtime"``.
    timeout_s
        Lockstep: longest wall-clock wait for one command [s].
    hold_periods
        Real time: periods the last command is held when commands are missing.
    """

    def __init__(self, link: JournalledLink, params: Params, *, mode: str = "lockstep",
                 timeout_s: float = 10.0, hold_periods: int = 5) -> None:
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        self.link = link
        self.params = params
        self.mode = mode
        self.timeout_s = timeout_s
        self.hold_periods = hold_periods
        self.dt_us = params.timing.control_dt_us
        self.stats = HilStats(mode)
        self.shadow = StateFeedback(lqr_gain(params))
        self.headers: list[wire.HeaderInfo] = []
        """Headers the firmware sent (its own configuration, e.g. its level calibration)."""
        self.run_commands: list[wire.Command] = []
        """The commands of the run phase, one per run frame, in order."""
        self.shadow_duties: list[np.ndarray] = []
        """The Python controller's duties on the twin's own estimate, one per run frame."""
        self.boot = boot_frames(params)
        self.seq = 0
        self._queue: list[tuple[bytes, float]] = []
        self._duties = np.zeros(2)
        self._misses = 0
        self._t0: float | None = None

    # --- the loop's interfaces ------------------------------------------------------
    def observe(self, phase: str, reading: Reading, battery_v: float) -> None:
        """Send one reading as a sensor frame and take the command that answers it.

        Raises
        ------
        FirmwareFault
            The firmware failed (module docstring), or the link itself did (a board
            unplugged: "link lost").
        """
        try:
            self._observe(phase, reading, battery_v)
        except OSError as exc:
            raise FirmwareFault(f"link lost at frame {self.seq}: {exc}") from None

    def _observe(self, phase: str, reading: Reading, battery_v: float) -> None:
        if self.seq == 0:
            self._start()
        self.seq += 1
        seq, t_us = self.seq, (self.seq - 1) * self.dt_us
        if self.mode == "realtime":
            self._sleep_until(self._due(seq))
        sent = wall()
        self.link.send(sensor_frame(seq, t_us, reading, battery_v))
        self.stats.frames += 1
        cmd = self._await_lockstep(seq, sent) if self.mode == "lockstep" else \
            self._await_realtime(seq, sent)
        if cmd is None:
            return  # real time: the last duties are held
        if cmd.status & wire.STATUS_FAULT:
            raise FirmwareFault(f"firmware reported a fault (status 0x{cmd.status:x}) "
                                f"answering frame {seq}")
        self._duties = np.array(cmd.duties) if cmd.armed else np.zeros(2)
        if phase == "run":
            self.run_commands.append(cmd)

    def __call__(self, x_est: np.ndarray) -> np.ndarray:
        """The duties of the command for the current frame (``x_est``: the twin's own
        estimate, used only for :attr:`shadow_duties`)."""
        self.shadow_duties.append(self.shadow(x_est))
        return self._duties.copy()

    def reset(self) -> None:
        """Nothing to reset: the firmware keeps its own state."""

    def _start(self) -> None:
        """Boot: in lockstep wait for the firmware's ready byte (0x00), then send the
        header. A board in real time is assumed running already: the header goes out
        at once."""
        wait = max(self.timeout_s, READY_TIMEOUT_S)
        if self.mode == "lockstep" and not self.link.wait_ready(wait):
            reason = self.link.link.exit_reason()
            raise FirmwareFault(f"firmware {reason} before it was ready" if reason else
                                f"firmware never ready: no 0x00 within {wait:g} s")
        self.link.send(header_frame(self.params))
        self._t0 = wall()

    # --- waiting for commands -------------------------------------------------------
    def _due(self, seq: int) -> float:
        assert self._t0 is not None
        return self._t0 + (seq - 1) * self.dt_us * 1e-6

    @staticmethod
    def _sleep_until(t: float) -> None:
        ahead = t - wall()
        if ahead > 0:
            time.sleep(ahead)

    def _next_piece(self, until: float) -> tuple[bytes, float] | None:
        """The next delimited piece from the firmware, waiting until wall time ``until``."""
        while not self._queue:
            remaining = until - wall()
            if remaining <= 0:
                return None
            pieces = self.link.receive(min(remaining, 0.05))
            if pieces:
                self._queue.extend((p, self.link.arrived) for p in pieces)
                break
            reason = self.link.link.exit_reason()
            if reason is not None:
                raise FirmwareFault(f"firmware {reason} before answering frame {self.seq}")
        return self._queue.pop(0)

    def _classify(self, piece: bytes, seq: int) -> wire.Command | None:
        """The command if it answers ``seq``; None for a command for an earlier frame
        (counted late) or a header of the firmware's (kept in :attr:`headers`)."""
        try:
            cmd = parse_firmware_frame(piece)
        except ProtocolError as exc:
            raise FirmwareFault(f"firmware sent a malformed command after frame {seq}: "
                                f"{exc}") from None
        if isinstance(cmd, wire.HeaderInfo):
            self.headers.append(cmd)
            return None
        if cmd.answers == seq % wire.U32:
            return cmd
        behind = (seq - cmd.answers) % wire.U32
        if 0 < behind < _HALF and cmd.answers != 0:
            self.stats.late += 1
            return None
        raise FirmwareFault(f"firmware answered frame {cmd.answers}, expected {seq}")

    def _accept(self, cmd: wire.Command, sent: float, arrived: float) -> wire.Command:
        self.stats.commands += 1
        self.stats.latencies_s.append(arrived - sent)
        return cmd

    def _await_lockstep(self, seq: int, sent: float) -> wire.Command:
        until = sent + self.timeout_s
        while True:
            got = self._next_piece(until)
            if got is None:
                self.stats.missing += 1
                raise FirmwareFault(f"firmware stopped answering: no command for frame "
                                    f"{seq} within {self.timeout_s:g} s")
            cmd = self._classify(got[0], seq)
            if cmd is not None:
                return self._accept(cmd, sent, got[1])

    def _await_realtime(self, seq: int, sent: float) -> wire.Command | None:
        until = self._due(seq + 1)
        while True:
            got = self._next_piece(until)
            if got is None:
                break
            cmd = self._classify(got[0], seq)
            if cmd is not None:
                if got[1] > until:  # read in time, arrived too late: as if read later
                    self.stats.late += 1
                    break
                self._misses = 0
                return self._accept(cmd, sent, got[1])
        self.stats.missing += 1
        self._misses += 1
        if self._misses > self.hold_periods:
            self._duties = np.zeros(2)
            raise FirmwareFault(
                f"fail safe: no command for {self._misses} periods in a row (last "
                f"{self.hold_periods} held), motors off at frame {seq}, t = "
                f"{(seq - 1) * self.dt_us * 1e-6:.2f} s")
        return None
