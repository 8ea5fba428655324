"""Recovery under random corruption: frames lost per corruption event, bad frames accepted.

    python benchmarks/bench_telemetry_recovery.py [--frames 60000] [--events 2000] [--seed 0]

A clean stream of sample frames (10 min at 100 Hz by default) is damaged by isolated
random events of one kind at a time, placed uniformly at random (about one per 30 frames,
so most events are far apart and the figure is per event): a flipped bit, an inserted
byte, a deleted byte, a burst of 1-64 random bytes overwriting the stream, and 1-64 random
bytes inserted. Every decoded row is checked against the frame the firmware sent with that
seq: "accepted bad" counts rows that differ (CRC-32 should make it 0).
"""

from __future__ import annotations

import argparse

import numpy as np

from telemetry import synthetic, wire
from telemetry.decoder import decode_bytes


def damage(stream: bytes, kind: str, events: int, rng: np.random.Generator) -> bytes:
    data = bytearray(stream)
    # apply from the end so earlier positions stay valid
    for pos in sorted(rng.integers(1, len(stream) - 1, events).tolist(), reverse=True):
        if kind == "bit_flip":
            data[pos] ^= 1 << int(rng.integers(0, 8))
        elif kind == "byte_insert":
            data[pos:pos] = bytes([int(rng.integers(0, 256))])
        elif kind == "byte_delete":
            del data[pos]
        elif kind == "burst_overwrite":
            n = int(rng.integers(1, 65))
            data[pos : pos + n] = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        elif kind == "garbage_insert":
            n = int(rng.integers(1, 65))
            data[pos:pos] = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    return bytes(data)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60_000)
    ap.add_argument("--events", type=int, default=2_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    _, frames = synthetic.frames(args.frames, seed=args.seed)
    stream = b"\x00" + b"".join(frames)
    rng = np.random.default_rng(args.seed)
    print(f"{args.frames} frames ({len(stream) / 1e6:.1f} MB), {args.events} events per kind")
    print(f"{'kind':<16} {'lost frames':>11} {'lost/event':>10} {'accepted bad':>12} "
          f"{'rejects':>8} {'resyncs':>8}")
    for kind in ("bit_flip", "byte_insert", "byte_delete", "burst_overwrite", "garbage_insert"):
        damaged = damage(stream, kind, args.events, rng)
        got, dec = decode_bytes(damaged)
        seqs = got["seq"]
        ok = (seqs >= 0) & (seqs < args.frames)
        bad = int((~ok).sum())
        for r in got[ok]:
            if wire.encode_sample(r, int(r["seq"])) != frames[int(r["seq"])]:
                bad += 1
        lost = args.frames - len(np.unique(seqs[ok]))
        print(f"{kind:<16} {lost:>11d} {lost / args.events:>10.3f} {bad:>12d} "
              f"{dec.stats.rejected:>8d} {dec.stats.resyncs:>8d}")


if __name__ == "__main__":
    main()
