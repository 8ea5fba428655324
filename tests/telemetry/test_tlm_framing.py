"""COBS and CRC-32: the pure-Python fallback against the C extension and published values."""

from __future__ import annotations

import zlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from telemetry import framing

cobs_ext = pytest.importorskip("cobs.cobs")


# Examples from Cheshire & Baker (1999) / the Wikipedia COBS article's table.
@pytest.mark.parametrize(
    ("raw", "encoded"),
    [
        (b"", b"\x01"),
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),
        (bytes(range(0, 255)), b"\x01\xff" + bytes(range(1, 255))),
    ],
)
def test_cobs_published_examples(raw: bytes, encoded: bytes) -> None:
    assert framing.py_cobs_encode(raw) == encoded
    assert framing.py_cobs_decode(encoded) == raw
    assert framing.cobs_encode(raw) == encoded


@given(st.binary(max_size=1200))
def test_python_cobs_matches_c_extension(data: bytes) -> None:
    enc = framing.py_cobs_encode(data)
    assert enc == cobs_ext.encode(data)
    assert 0 not in enc
    assert framing.py_cobs_decode(enc) == data


@given(st.binary(max_size=300))
def test_python_cobs_decode_agrees_on_garbage(data: bytes) -> None:
    # both implementations must accept and reject the same inputs
    try:
        expected = cobs_ext.decode(data)
    except cobs_ext.DecodeError:
        with pytest.raises(framing.CobsError):
            framing.py_cobs_decode(data)
    else:
        assert framing.py_cobs_decode(data) == expected


def test_crc_check_value_and_residue() -> None:
    # CRC-32/ISO-HDLC check value from the CRC catalogue (reveng): "123456789" -> 0xCBF43926
    assert framing.crc32(b"123456789") == 0xCBF43926
    body = b"any body at all"
    assert zlib.crc32(body + framing.crc32(body).to_bytes(4, "little")) == framing.CRC_RESIDUE


@given(st.binary(max_size=400))
def test_frame_round_trip(body: bytes) -> None:
    wire_bytes = framing.frame(body)
    assert wire_bytes.endswith(b"\x00") and 0 not in wire_bytes[:-1]
    assert framing.unframe(wire_bytes[:-1]) == body
