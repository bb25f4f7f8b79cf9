"""Binomial rates and their Wilson score intervals (pure Python)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

#: The two-sided 95 % normal quantile.
Z95 = 1.959964


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial rate k/n; (0, 1) when n = 0 (nothing is known)."""
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"k={k}, n={n}: need 0 <= k <= n")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def rate(k: int, n: int) -> float:
    """k / n, or NaN when n = 0."""
    return k / n if n else math.nan


def rate_with_interval(k: int, n: int, z: float = Z95) -> tuple[float, float, float]:
    """(rate, lo, hi)."""
    lo, hi = wilson_interval(k, n, z)
    return rate(k, n), lo, hi


def intervals_separate(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether two (lo, hi) intervals do not overlap."""
    return a[1] < b[0] or b[1] < a[0]


def median(values: Iterable[float | None]) -> float:
    """Median of the finite values (NaN if none)."""
    v = sorted(float(x) for x in values if x is not None and x == x and math.isfinite(float(x)))
    if not v:
        return math.nan
    m = len(v) // 2
    return v[m] if len(v) % 2 else 0.5 * (v[m - 1] + v[m])
