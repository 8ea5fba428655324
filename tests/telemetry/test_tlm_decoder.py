"""Decoder cases with hand-built frames: each reason code and event, wraps, the header."""

from __future__ import annotations

import numpy as np

from telemetry import framing, synthetic, wire
from telemetry.decoder import StreamDecoder, decode_bytes

ROWS, FRAMES = synthetic.frames(10)


def body(k: int) -> bytes:
    """Frame k's body without its CRC (undo the framing)."""
    return framing.unframe(FRAMES[k][:-1])


def test_clean_stream_decodes_exactly() -> None:
    # expected: the rows the frames were encoded from, at float32 precision on the wire
    rows, dec = decode_bytes(b"\x00" + b"".join(FRAMES))
    assert dec.stats.frames == 10 and dec.stats.rejected == 0 and dec.stats.resyncs == 0
    assert rows["seq"].tolist() == list(range(10))
    assert rows["t_us"].tolist() == ROWS["t_us"].tolist()
    for name in ("imu_ax", "imu_gz", "enc_rw", "enc_wheel", "loop_overruns"):
        assert rows[name].tolist() == ROWS[name].tolist()
    for name in ("est_roll", "duty_rw", "battery_v"):
        np.testing.assert_array_equal(rows[name], ROWS[name].astype(np.float32))
    assert dec.stats.duration_us == 90_000 and abs(dec.stats.rate_hz - 100.0) < 1e-9


def test_unknown_schema_and_type_are_counted_not_fatal() -> None:
    v9 = bytearray(body(3))
    v9[1] = 9  # a schema version this decoder does not know, with a valid CRC
    t7 = bytearray(body(4))
    t7[0] = 0x77
    data = FRAMES[0] + framing.frame(bytes(v9)) + framing.frame(bytes(t7)) + FRAMES[5]
    rows, dec = decode_bytes(data)
    assert rows["seq"].tolist() == [0, 5]
    assert dec.stats.rejects["unknown_schema"].count == 1
    assert dec.stats.rejects["unknown_schema"].first_offsets == [len(FRAMES[0])]
    assert dec.stats.rejects["unknown_type"].count == 1
    # the two skipped frames still show as a gap: seq 1..4 did not arrive as samples
    assert dec.stats.dropped_frames == 4


def test_wrong_length_with_good_crc() -> None:
    short = framing.frame(body(2)[:-4])
    rows, dec = decode_bytes(FRAMES[1] + short + FRAMES[3])
    assert dec.stats.rejects["length"].count == 1
    assert rows["seq"].tolist() == [1, 3]


def test_crc_fail_offset() -> None:
    bad = bytearray(FRAMES[1])
    bad[10] ^= 0x40  # a payload byte (not 0x00 after the flip: 0x40 differs from it)
    if bad[10] == 0:
        bad[10] = 1
    data = FRAMES[0] + bytes(bad) + FRAMES[2]
    rows, dec = decode_bytes(data)
    assert rows["seq"].tolist() == [0, 2]
    assert dec.stats.rejects["crc_fail"].first_offsets == [len(FRAMES[0])]
    assert dec.stats.resyncs == 1 and dec.stats.to_json()["crc_errors"] == 1


def _sample(seq: int, t_us: int) -> bytes:
    r = ROWS[:1].copy()
    r["t_us"] = t_us
    return wire.encode_sample(r, seq)


def test_time_backwards_and_seq_events() -> None:
    data = b"".join([_sample(0, 0), _sample(1, 10_000), _sample(2, 5_000), _sample(6, 15_000),
                     _sample(3, 20_000)])
    rows, dec = decode_bytes(data)
    ev = dec.stats.events
    assert ev["time_backwards"].count == 1
    assert ev["time_backwards"].first_offsets == [2 * len(_sample(0, 0))]
    assert ev["seq_gap"].count == 1 and dec.stats.dropped_frames == 3
    assert ev["seq_reset"].count == 1
    assert rows["t_us"].tolist() == [0, 10_000, 5_000, 15_000, 20_000]  # kept as sent
    # forward time only: 10 ms + 10 ms + 5 ms (the 5 ms backwards step is excluded)
    assert dec.stats.duration_us == 25_000


def test_32_bit_wraps_of_seq_and_time_unwrap() -> None:
    top = (1 << 32) - 1
    data = _sample(top - 1, top - 15_000) + _sample(top, top - 5_000) + _sample(0, 5_000 - 1)
    rows, dec = decode_bytes(data)
    assert rows["seq"].tolist() == [top - 1, top, top + 1]
    assert rows["t_us"].tolist() == [top - 15_000, top - 5_000, top + 5_000]
    assert dec.stats.events["seq_gap"].count == 0
    assert dec.stats.events["time_backwards"].count == 0


def test_header_is_decoded_and_counted_in_seq() -> None:
    info = wire.HeaderInfo(10_000, "fw", np.arange(12.0).reshape(2, 6), {"kf_q": 0.001})
    data = wire.encode_header(info, 0, 0) + wire.encode_sample(ROWS[0], 1)
    rows, dec = decode_bytes(data)
    assert dec.stats.frames_by_type == {"sample": 1, "header": 1}
    assert dec.stats.events["seq_gap"].count == 0
    (h,) = dec.headers
    np.testing.assert_array_equal(h.info.gains, info.gains)
    assert h.info.params["kf_q"] == np.float32(0.001)
    assert len(rows) == 1


def test_count_only_decoder_keeps_no_rows() -> None:
    dec = StreamDecoder(keep_rows=False)
    dec.feed(b"".join(FRAMES))
    dec.finish()
    assert dec.stats.frames == 10 and len(dec.take_rows()) == 0


def test_break_stream_marks_cut_frame_truncated() -> None:
    dec = StreamDecoder()
    dec.feed(FRAMES[0] + FRAMES[1][:30])
    dec.break_stream()  # the port went away mid-frame
    dec.feed(FRAMES[1][30:] + FRAMES[2])  # the rest after reconnect must not glue on
    dec.finish()
    assert dec.take_rows()["seq"].tolist() == [0, 2]
    assert dec.stats.rejects["truncated"].count == 1
