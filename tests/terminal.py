"""Run a command with its stderr on a real pseudo-terminal (progress bars draw only there)."""

from __future__ import annotations

import fcntl
import os
import struct
import subprocess
import termios
import threading


def run_with_stderr_on_a_terminal(argv: list[str]) -> tuple[int, str, str]:
    """Run ``argv`` with stdout a pipe and stderr a real pseudo-terminal; (code, out, err)."""
    master, slave = os.openpty()
    # A terminal of 24 x 100 characters (a new pty has size 0 x 0: tqdm draws nothing).
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    chunks: list[bytes] = []

    def drain() -> None:  # read as it comes, so a full pty buffer never blocks the child
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the child closed its end
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    out, _ = proc.communicate(timeout=120)
    reader.join(timeout=10)
    os.close(master)
    return proc.returncode, out, b"".join(chunks).decode("utf-8", "replace")
