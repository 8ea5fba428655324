"""twin.numeric.clip gives np.clip's values bit for bit."""

from __future__ import annotations

import numpy as np

from twin.numeric import clip


def test_clip_matches_np_clip_bitwise() -> None:
    rng = np.random.default_rng(0)
    a = np.concatenate([rng.normal(0.0, 2.0, 1000), rng.normal(0.0, 5e4, 1000),
                        [np.nan, -np.nan, np.inf, -np.inf, 0.0, -0.0, 1.0, -1.0]])
    for lo, hi in ((-1.0, 1.0), (-32768, 32767)):
        expected = np.clip(a, lo, hi)
        got = clip(a, lo, hi)
        assert got.dtype == expected.dtype
        assert got.tobytes() == expected.tobytes()
