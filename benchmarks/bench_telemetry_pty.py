"""60 s emulate -> record -> decode over a pseudo-terminal at 115200 and 921600 baud.

    python benchmarks/bench_telemetry_pty.py [--seconds 60] [--speed 1] [--source twin]

The emulator (twin rows, real time by default; ``--speed 0`` = as fast as the baud allows)
writes a pty in a thread; the recorder (pyserial, the same code as ``telemetry record``)
journals the other side; the journal is then decoded and compared with the same emulation
written straight to a file. Zero loss means: identical decoded tables, no rejected frame,
no sequence gap.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from telemetry import emulator, synthetic
from telemetry.recorder import record
from telemetry.sources import decode_file
from twin.runlog import DTYPE


def rows_for(source: str, seconds: float) -> np.ndarray:
    if source == "synthetic":
        return synthetic.table(round(seconds * 100))
    from twin.loop import stream

    return np.array(list(stream(seconds=seconds)), dtype=DTYPE)


def run(tmp: Path, rows: np.ndarray, baud: int, speed: float) -> None:
    link = emulator.Link(baud=baud)
    header = emulator.header_from_twin()
    ref = tmp / f"ref{baud}.bin"
    emulator.emulate(iter(rows), emulator.FileSink(ref), header=header, link=link)
    dev = tmp / f"robot{baud}"
    sink = emulator.PtySink(link=dev)
    done = threading.Event()
    journal = tmp / f"j{baud}.tlmj"

    def emulate() -> None:
        try:
            emulator.emulate(iter(rows), sink, header=header, link=link, speed=speed,
                             start_delay=0.3)
        finally:
            done.set()

    th = threading.Thread(target=emulate, daemon=True)
    t0 = time.monotonic()
    th.start()
    status = record(str(dev), baud, journal, stop=done.is_set)
    wall = time.monotonic() - t0
    th.join()
    got, want = decode_file(journal), decode_file(ref)
    same = got.rows.tobytes() == want.rows.tobytes()
    print(f"{baud:>7} baud: {got.frames} frames ({len(got.rows)} samples), "
          f"{got.stats.bytes} bytes in {wall:.1f} s wall, rejected {got.stats.rejected}, "
          f"seq gaps {got.stats.events['seq_gap'].count}, dropped {got.stats.dropped_frames}, "
          f"tx drops {int(want.rows['tx_drops'].max()) if len(want.rows) else 0}, "
          f"identical to file emulation: {same}, recorder disconnects {status.disconnects}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--source", choices=("twin", "synthetic"), default="twin")
    args = ap.parse_args()
    rows = rows_for(args.source, args.seconds)
    print(f"{len(rows)} rows from the {args.source}, speed {args.speed}")
    with tempfile.TemporaryDirectory() as tmp:
        for baud in (115200, 921600):
            run(Path(tmp), rows, baud, args.speed)


if __name__ == "__main__":
    main()
