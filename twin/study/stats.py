"""Success rates with a confidence interval."""

from __future__ import annotations

import math

Z95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile, Φ⁻¹(0.975)."""


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (Wilson 1927; Newcombe 1998).

    With p̂ = k/n::

        centre = (p̂ + z²/2n) / (1 + z²/n)
        half   = z / (1 + z²/n) · sqrt(p̂(1 − p̂)/n + z²/4n²)

    Unlike the normal (Wald) interval p̂ ± z sqrt(p̂(1 − p̂)/n), it stays inside [0, 1]
    and does not collapse to zero width at 0/n or n/n, which is where a stability study
    spends most of its points (all seeds balance, or none do). With 8 seeds that all
    balance, the 95 % interval is [0.68, 1]. Returns (nan, nan) for n = 0.
    """
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)
