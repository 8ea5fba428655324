"""Decode throughput and peak memory on a large synthetic log (default: 1 h at 100 Hz).

    python benchmarks/bench_telemetry_decode.py [--hours 1.0]

Builds the raw byte stream the firmware would send (a sample frame per 10 ms step and a
header frame per 100 samples) from deterministic synthetic rows, writes it to a temporary
file, then times three paths over it: ``decode_file`` into an in-memory table, streaming
decode into Parquet (``telemetry decode``'s path) and the count-only ``info`` path. Time is
measured without tracemalloc; peak Python heap is measured in a second run with it.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

from telemetry import synthetic, wire
from telemetry.output import TableWriter
from telemetry.sources import decode_file
from twin import runlog


def build(path: Path, n: int) -> int:
    """Write n samples (+ headers) to path in 1-hour-sized pieces; returns frames written."""
    header = wire.HeaderInfo(10000, "bench", np.ones((2, 6)), {"acc_lsb_g": 16384.0})
    frames = 0
    seq = 0
    with path.open("wb") as fh:
        fh.write(b"\x00")
        step = 60_000
        for start in range(0, n, step):
            rows = synthetic.table(min(step, n - start), seed=start, t0_us=start * 10000)
            out = []
            for i in range(0, len(rows), 100):
                out.append(wire.encode_header(header, seq, int(rows["t_us"][i])))
                block = rows[i : i + 100]
                out.extend(wire.encode_samples(block, np.arange(seq + 1, seq + 1 + len(block))))
                seq += 1 + len(block)
            fh.write(b"".join(out))
            frames += len(out)
    return frames


def measure(label: str, fn: Callable[[], object], size: int, frames: int) -> None:
    t0 = time.perf_counter()
    fn()
    wall = time.perf_counter() - t0
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"{label:<28} {wall:6.2f} s  {size / wall / 1e6:7.1f} MB/s  "
          f"{frames / wall / 1e3:7.0f} kframes/s  peak heap {peak / 1e6:7.1f} MB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    args = ap.parse_args()
    n = round(args.hours * 3600 * 100)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "big.bin"
        t0 = time.perf_counter()
        frames = build(log, n)
        size = log.stat().st_size
        print(f"log: {n} samples + {frames - n} headers = {frames} frames, {size / 1e6:.1f} MB "
              f"(built in {time.perf_counter() - t0:.1f} s)")
        table_bytes = n * runlog.DTYPE.itemsize
        print(f"decoded table itself: {table_bytes / 1e6:.1f} MB")

        def to_table() -> None:
            r = decode_file(log)
            assert len(r.rows) == n and r.stats.rejected == 0

        def to_parquet() -> None:
            w = TableWriter(Path(tmp) / "out.parquet")
            decode_file(log, on_rows=w.write)
            w.close()
            assert w.rows == n

        def info() -> None:
            r = decode_file(log, keep_rows=False)
            assert r.stats.frames == frames

        measure("decode -> in-memory table", to_table, size, frames)
        measure("decode -> Parquet (stream)", to_parquet, size, frames)
        measure("info (count only)", info, size, frames)


if __name__ == "__main__":
    main()
