"""Telling a text log from a frame stream by its first line (``textlog.starts_with_text``).

The decision picks the error a user sees when a file yields no frame: "needs a column
map" for a text log, "no frame" for anything else. Expected values: a firmware banner is
text; a blank line, invalid UTF-8, a control byte or a 0x00 before the first newline are
not; random bytes are called text about once in 370 streams (a run of printable ASCII
then a newline: the sum over k >= 1 of (95/256)^k / 256 is 1/435, plus the rare valid
multi-byte UTF-8 sequences), so 2000 seeded streams give a handful; accepting any line
without control characters would let through 1 in 31 (65 of 2000).
"""

from __future__ import annotations

import numpy as np
import pytest

from telemetry import textlog


@pytest.mark.parametrize(
    ("head", "is_text"),
    [
        (b"UniBot v1.2 boot\r\nt_ms,roll\n", True),
        ("ângulo,°\n".encode(), True),
        (b"\n\x93\x00\x17", False),
        (b"   \r\n", False),
        (b"abc\xff\xfe\n", False),
        (b"abc\x02def\n", False),
        (b"abc\x00def\n", False),
        (b"no newline at all", False),
    ],
)
def test_first_line_decides(head: bytes, is_text: bool) -> None:
    assert textlog.starts_with_text([head]) is is_text


def test_first_line_may_span_chunks() -> None:
    assert textlog.starts_with_text([b"t_ms,ro", b"ll,pitch\n1,2,3\n"])
    assert not textlog.starts_with_text([b"t_ms,ro", b"\x01ll\n"])


def test_random_bytes_are_rarely_taken_for_text() -> None:
    rng = np.random.default_rng(7)
    hits = sum(textlog.starts_with_text([rng.bytes(512)]) for _ in range(2000))
    # Expected about 2000 / 370 = 5.4; 15 is above its Poisson 99.9th percentile and far
    # below the 65 that a rule without the blank and UTF-8 checks would give.
    assert hits <= 15
