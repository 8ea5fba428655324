"""Property tests: damaged streams never cost an untouched frame and never pass a bad one.

A frame counts as *untouched* when every byte from the delimiter before it through its own
delimiter survives, unmodified and contiguous. COBS framing promises exactly that such a
frame decodes (the delimiters bound it); CRC-32 promises that a damaged one is rejected
(a random error passes with probability 2**-32, never in these finite examples).
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from telemetry import synthetic, wire
from telemetry.decoder import MAX_FRAME, StreamDecoder, decode_bytes

N = 30
ROWS, FRAMES = synthetic.frames(N, seed=3)
STREAM = b"\x00" + b"".join(FRAMES)
SPANS = []  # (first byte incl. the preceding delimiter, own delimiter), per frame
_pos = 1
for _f in FRAMES:
    SPANS.append((_pos - 1, _pos + len(_f) - 1))
    _pos += len(_f)

edit = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, len(STREAM) - 1), st.integers(0, 7)),
    st.tuples(st.just("insert"), st.integers(0, len(STREAM)), st.binary(min_size=1, max_size=40)),
    st.tuples(st.just("delete"), st.integers(0, len(STREAM) - 1), st.integers(1, 40)),
)


def apply(edits: list[tuple]) -> tuple[bytes, list[int]]:
    """The damaged stream, and for each of its bytes the original index (-1: new/changed)."""
    data = list(STREAM)
    src = list(range(len(STREAM)))
    for kind, pos, arg in edits:
        pos = min(pos, len(data) - (kind != "insert"))
        if pos < 0:
            continue
        if kind == "flip":
            data[pos] ^= 1 << arg
            src[pos] = -1
        elif kind == "insert":
            data[pos:pos] = list(arg)
            src[pos:pos] = [-1] * len(arg)
        else:
            del data[pos : pos + arg]
            del src[pos : pos + arg]
    return bytes(data), src


def untouched(src: list[int]) -> set[int]:
    where = {s: i for i, s in enumerate(src) if s >= 0}
    keep = set()
    for k, (a, b) in enumerate(SPANS):
        p = where.get(a)
        if p is not None and src[p : p + b - a + 1] == list(range(a, b + 1)):
            keep.add(k)
    return keep


def assert_only_true_frames(rows: np.ndarray) -> None:
    """Every accepted row re-encodes to the very frame the firmware sent with that seq."""
    for r in rows:
        seq = int(r["seq"])
        assert 0 <= seq < N, f"accepted a frame with invented seq {seq}"
        assert wire.encode_sample(r, seq) == FRAMES[seq], f"accepted a corrupted frame {seq}"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(edit, min_size=1, max_size=8))
def test_corruption_costs_only_touched_frames(edits: list[tuple]) -> None:
    data, src = apply(edits)
    rows, dec = decode_bytes(data)
    got = set(rows["seq"].tolist())
    assert untouched(src) <= got
    assert_only_true_frames(rows)
    assert dec.stats.bytes == len(data)


@settings(max_examples=100, deadline=None)
@given(st.binary(min_size=0, max_size=3000), st.integers(0, N))
def test_garbage_between_frames(garbage: bytes, at: int) -> None:
    # garbage after a delimiter: the frames on both sides survive unless the garbage has
    # no 0x00, in which case it merges with the next frame and takes that one only
    cut = SPANS[at][0] + 1 if at < N else len(STREAM)
    data = STREAM[:cut] + garbage + STREAM[cut:]
    rows, _ = decode_bytes(data)
    got = set(rows["seq"].tolist())
    lost = set() if (garbage.endswith(b"\x00") or not garbage or at == N) else {at}
    assert got >= set(range(N)) - lost
    assert_only_true_frames(rows)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, len(STREAM)))
def test_truncation_at_any_byte_keeps_every_complete_frame(cut: int) -> None:
    rows, dec = decode_bytes(STREAM[:cut])
    # frame k is complete when its last data byte (just before its delimiter) is in
    expected = [k for k, (_, end) in enumerate(SPANS) if end - 1 < cut]
    assert rows["seq"].tolist() == expected
    assert_only_true_frames(rows)
    assert dec.stats.rejected == sum(r.count for r in dec.stats.rejects.values())
    assert dec.stats.rejected == dec.stats.rejects["truncated"].count <= 1


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(1, len(STREAM)), max_size=20))
def test_chunking_does_not_change_the_result(cuts: list[int]) -> None:
    damaged = STREAM[:500] + b"\x07\x07garbage" + STREAM[500:]
    whole_rows, whole = decode_bytes(damaged)
    dec = StreamDecoder()
    prev = 0
    for c in [*sorted(cuts), len(damaged)]:
        dec.feed(damaged[prev:c])
        prev = c
    dec.finish()
    assert dec.take_rows().tobytes() == whole_rows.tobytes()  # NaN-safe exact equality
    assert dec.stats.to_json() == whole.stats.to_json()


@settings(max_examples=30, deadline=None)
@given(st.binary(min_size=MAX_FRAME + 1, max_size=4 * MAX_FRAME))
def test_overlong_run_is_dropped_and_memory_stays_bounded(raw: bytes) -> None:
    junk = raw.replace(b"\x00", b"\x01")  # a run with no delimiter at all
    dec = StreamDecoder()
    for i in range(0, len(junk), 100):  # arrives in small pieces, as from a port
        dec.feed(junk[i : i + 100])
        assert len(dec._tail) <= MAX_FRAME + 100
    dec.feed(b"\x00" + STREAM)
    dec.finish()
    assert dec.stats.rejects["length"].count == 1
    assert dec.take_rows()["seq"].tolist() == list(range(N))
