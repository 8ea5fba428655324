"""Peak memory against log length: ``telemetry info`` on run-log CSVs and raw streams, and
the refusal of a study too large to run.

    python benchmarks/bench_memory.py [--rows 10000 100000 1000000]

Each measurement is a fresh process (``python -m telemetry info FILE``) whose peak
resident set size ``/usr/bin/time -f %M`` reports: what the machine sees, the
interpreter, NumPy and the decoder included (``time`` is a small process, so the child
does not inherit this script's own high-water mark as a forked child would). The logs
are deterministic synthetic rows (:mod:`telemetry.synthetic`, 100 Hz)
written in pieces, so building them costs the benchmark little memory. A flat column
means memory does not grow with the log's length.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_telemetry_decode import build as build_raw  # noqa: E402

from telemetry import synthetic  # noqa: E402
from twin import runlog  # noqa: E402

PIECE = 50_000
"""Rows generated and written per piece [rows]."""


def build_csv(path: Path, n: int) -> None:
    """A run-log CSV of n synthetic rows (``twin.runlog.write_csv``'s format)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        for start in range(0, n, PIECE):
            rows = synthetic.table(min(PIECE, n - start), seed=start, t0_us=start * 10_000)
            fh.write(runlog.to_csv_text(rows, header=start == 0))


def peak_mb(argv: list[str]) -> tuple[float, int]:
    """Peak RSS [MB] and exit code of ``python ARGV`` in a fresh process."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.NamedTemporaryFile("r", suffix=".txt") as out:
        proc = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", out.name, sys.executable,
                               *argv], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, check=False)
        kb = float(Path(out.name).read_text().split()[-1])
    return kb / 1024.0, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    args = ap.parse_args()
    print(f"{'rows':>10} {'CSV MB':>8} {'info CSV peak':>14} {'raw MB':>8} "
          f"{'info raw peak':>14}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.rows:
            csv_path, raw_path = Path(tmp) / f"{n}.csv", Path(tmp) / f"{n}.bin"
            build_csv(csv_path, n)
            build_raw(raw_path, n)
            csv_peak, csv_code = peak_mb(["-m", "telemetry", "info", str(csv_path)])
            raw_peak, raw_code = peak_mb(["-m", "telemetry", "info", str(raw_path)])
            assert csv_code == raw_code == 0, (csv_code, raw_code)
            print(f"{n:>10} {csv_path.stat().st_size / 1e6:>8.1f} {csv_peak:>11.1f} MB "
                  f"{raw_path.stat().st_size / 1e6:>8.1f} {raw_peak:>11.1f} MB", flush=True)
            csv_path.unlink()
            raw_path.unlink()
        spec = Path(tmp) / "huge.toml"
        spec.write_text('[study]\nname = "huge"\nseeds = 1\nseconds = 1.0\n'
                        'samples = 1000000000\n\n[[vary]]\nname = "robot.rw_mass"\n'
                        'random = { low = 0.3, high = 0.6 }\n')
        peak, code = peak_mb(["-m", "twin", "study", str(spec), "--out", str(Path(tmp) / "o"),
                              "--no-progress"])
        print(f"twin study with samples = 1e9: exit {code}, peak {peak:.1f} MB")


if __name__ == "__main__":
    main()
