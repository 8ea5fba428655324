"""Small firmwares in Python for the fault tests of ``twin hil`` (run as programs).

    python misbehaving_firmware.py BEHAVIOUR N PORT

Every behaviour answers the first N sensor frames correctly (motors off, status armed)
and then: ``good`` keeps doing so; ``crash`` exits with status 3; ``segv`` kills itself
with SIGSEGV; ``stall`` stops answering (keeps running); ``late`` sleeps 0.3 s before each
further answer; ``wrong`` answers the frame after the current one; ``garbage`` sends
bytes that are no frame; ``twice`` answers every further frame twice (the second is an
answer to an earlier frame by the time it is read).
"""

from __future__ import annotations

import os
import signal
import sys
import time
import tty

from telemetry import wire
from telemetry.framing import unframe
from telemetry.hil.protocol import command_frame


def main() -> None:
    behaviour, n, port = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    fd = os.open(port, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    os.write(fd, b"\x00")  # ready (docs/hil.md: boot)
    buf = b""
    answered = 0
    own_seq = 0
    while True:
        chunk = os.read(fd, 4096)
        if not chunk:
            return
        buf += chunk
        *pieces, buf = buf.split(b"\x00")
        for piece in pieces:
            if not piece:
                continue
            body = unframe(piece)
            if body[0] != wire.MSG_SAMPLE:
                continue
            seq = int.from_bytes(body[4:8], "little")
            t_us = int.from_bytes(body[8:12], "little")
            answers = seq
            if answered >= n:
                if behaviour == "crash":
                    sys.exit(3)
                if behaviour == "segv":
                    os.kill(os.getpid(), signal.SIGSEGV)
                if behaviour == "stall":
                    time.sleep(3600)
                if behaviour == "late":
                    time.sleep(0.3)
                if behaviour == "wrong":
                    answers = seq + 1
                if behaviour == "garbage":
                    os.write(fd, b"\x01\x02hello\x00")
                    continue
            own_seq += 1
            out = command_frame(answers, wire.STATUS_ARMED, (0, 0), 1000, own_seq, t_us)
            os.write(fd, out)
            if behaviour == "twice" and answered >= n:
                own_seq += 1
                os.write(fd, command_frame(answers, wire.STATUS_ARMED, (0, 0), 1000,
                                           own_seq, t_us))
            answered += 1


if __name__ == "__main__":
    main()
