"""Small firmwares in Python for the fault tests of ``twin hil`` (run as programs).

    python misbehaving_firmware.py BEHAVIOUR N PORT

PORT is a terminal's path, or ``fd:N`` for an inherited descriptor (the master side of a
pseudo-terminal whose slave the twin opens as a serial port: a board in real time).

Every behaviour answers the first N sensor frames correctly (motors off, status armed)
and then: ``good`` keeps doing so; ``crash`` exits with status 3; ``segv`` kills itself
with SIGSEGV; ``stall`` stops answering (keeps running); ``late`` sleeps 0.3 s before each
further answer; ``wrong`` answers the frame after the current one; ``garbage`` sends
bytes that are no frame; ``twice`` answers every further frame twice (the second is an
answer to an earlier frame by the time it is read).

Written from docs/telemetry-format.md alone, with the standard library only (it starts in
milliseconds, and checks the docs as a third party's firmware would).
"""

from __future__ import annotations

import os
import signal
import struct
import sys
import time
import tty
import zlib

MSG_SAMPLE, MSG_COMMAND, STATUS_ARMED = 0x02, 0x03, 0x1
COMMAND = struct.Struct("<BBHII I I hh H H 6f")


def cobs_encode(data: bytes) -> bytes:
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes([len(block) + 1]) + block
            block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out += b"\xff" + block
                block = bytearray()
    return bytes(out + bytes([len(block) + 1]) + block)


def cobs_decode(data: bytes) -> bytes:
    out, i = bytearray(), 0
    while i < len(data):
        code = data[i]
        out += data[i + 1:i + code]
        i += code
        if code < 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


def command_frame(answers: int, status: int, pwm: tuple[int, int], pwm_max: int,
                  seq: int, t_us: int) -> bytes:
    body = COMMAND.pack(MSG_COMMAND, 1, 0, seq, t_us, answers, status, *pwm, pwm_max, 0,
                        *([float("nan")] * 6))
    return cobs_encode(body + struct.pack("<I", zlib.crc32(body))) + b"\x00"


def main() -> None:
    behaviour, n, port = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    if port.startswith("fd:"):
        fd = int(port[3:])
    else:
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
            body = cobs_decode(piece)
            if body[0] != MSG_SAMPLE:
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
            out = command_frame(answers, STATUS_ARMED, (0, 0), 1000, own_seq, t_us)
            os.write(fd, out)
            if behaviour == "twice" and answered >= n:
                own_seq += 1
                os.write(fd, command_frame(answers, STATUS_ARMED, (0, 0), 1000,
                                           own_seq, t_us))
            answered += 1


if __name__ == "__main__":
    main()
