"""COBS framing with a 0x00 delimiter and a CRC-32 on every frame.

A frame on the wire is ``COBS(body || crc32_le(body)) || 0x00`` (docs/telemetry-format.md).
COBS (Cheshire & Baker, "Consistent Overhead Byte Stuffing", IEEE/ACM ToN 1999) removes
every 0x00 from the encoded bytes, so a 0x00 always ends a frame and a receiver that lost
sync picks up again at the next delimiter.

The ``cobs`` package's C extension is used when it is importable; the pure-Python
functions here are the fallback and are tested against it.
"""

from __future__ import annotations

import zlib

DELIMITER = b"\x00"
CRC_SIZE = 4
CRC_RESIDUE = 0x2144DF1C
"""CRC-32 (IEEE 802.3) of any message followed by its own little-endian CRC.

Checking ``zlib.crc32(body_with_crc) == CRC_RESIDUE`` verifies a frame in one call
without slicing the CRC off (the CRC's "magic check value" property).
"""


class CobsError(ValueError):
    """Bytes that are not a valid COBS encoding."""


def py_cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (pure Python; the output holds no 0x00 byte).

    Overhead is one code byte per started 254-byte run of non-zero input, at least one.
    A trailing full 254-byte run gets no extra code byte (as the ``cobs`` package does).
    """
    out = bytearray()
    start = 0
    n = len(data)
    while True:
        z = data.find(0, start, start + 254)
        if z < 0:
            end = min(start + 254, n)
            out.append(end - start + 1 if end - start < 254 else 0xFF)
            out += data[start:end]
            if end == n:
                break
            start = end
            continue
        out.append(z - start + 1)
        out += data[start:z]
        start = z + 1
        if start == n:
            out.append(1)
            break
    return bytes(out)


def py_cobs_decode(data: bytes) -> bytes:
    """Decode one COBS-encoded frame (pure Python, without its delimiter).

    Raises
    ------
    CobsError
        A 0x00 inside the frame, or a code byte pointing past the end.
    """
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsError(f"zero byte at {i}")
        j = i + code
        if j > n:
            raise CobsError(f"code byte at {i} runs past the end")
        block = data[i + 1 : j]
        if 0 in block:
            raise CobsError(f"zero byte in block at {i}")
        out += block
        if code < 0xFF and j < n:
            out.append(0)
        i = j
    return bytes(out)


try:  # the C extension of the ``cobs`` package (optional extra "telemetry")
    from cobs import cobs as _cobs_ext

    def cobs_encode(data: bytes) -> bytes:
        """COBS-encode ``data`` (C extension)."""
        return _cobs_ext.encode(data)

    def cobs_decode(data: bytes) -> bytes:
        """Decode one COBS frame without its delimiter (C extension).

        Raises
        ------
        CobsError
            The bytes are not a valid COBS encoding.
        """
        try:
            return _cobs_ext.decode(data)
        except _cobs_ext.DecodeError as exc:
            raise CobsError(str(exc)) from None

    HAVE_C_COBS = True
except ImportError:  # pragma: no cover - exercised only without the extra
    cobs_encode = py_cobs_encode
    cobs_decode = py_cobs_decode
    HAVE_C_COBS = False


def crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC (zlib, Ethernet): poly 0x04C11DB7 reflected, init and xorout 0xFFFFFFFF."""
    return zlib.crc32(data) & 0xFFFFFFFF


def frame(body: bytes) -> bytes:
    """The wire bytes of one frame: ``COBS(body || crc32_le(body)) || 0x00``."""
    return cobs_encode(body + crc32(body).to_bytes(CRC_SIZE, "little")) + DELIMITER


def unframe(encoded: bytes) -> bytes:
    """The checked body of one frame given without its delimiter (CRC removed).

    Raises
    ------
    CobsError
        Not valid COBS.
    ValueError
        Too short to hold a CRC, or the CRC does not match.
    """
    raw = cobs_decode(encoded)
    if len(raw) < CRC_SIZE:
        raise ValueError("frame shorter than its CRC")
    if zlib.crc32(raw) != CRC_RESIDUE:
        raise ValueError("CRC mismatch")
    return raw[:-CRC_SIZE]
