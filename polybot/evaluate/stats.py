"""Success-rate statistics: the Wilson score interval.

With ten evaluation layouts per cell a success rate is a coarse number (0.0, 0.1, …, 1.0); the
Wilson 95% interval says how coarse. Unlike the normal approximation it stays inside [0, 1] and
is not degenerate at k = 0 or k = n.
"""

from __future__ import annotations

import math
from typing import Final

from polybot.errors import InvalidArgumentError

Z_95: Final = 1.959963984540054
"""Two-sided 95% standard-normal quantile."""


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval for k successes in n Bernoulli trials.

    `centre = (p + z²/2n) / (1 + z²/n)`, `half = z / (1 + z²/n) · sqrt(p(1−p)/n + z²/4n²)` with
    p = k/n. n = 0 gives the uninformative (0, 1).

    Args:
        k: successes, 0 ≤ k ≤ n.
        n: trials, n ≥ 0.
        z: standard-normal quantile (default: 95% two-sided).

    Returns:
        (lower, upper), both in [0, 1].

    Raises:
        InvalidArgumentError: k or n out of range.
    """
    for name, v in (("k", k), ("n", n)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise InvalidArgumentError(f"{name} must be an integer; got {v!r}")
    if n < 0 or not 0 <= k <= n:
        raise InvalidArgumentError(f"need 0 <= k <= n; got k={k}, n={n}")
    if not (math.isfinite(z) and z > 0):
        raise InvalidArgumentError(f"z must be a positive number; got {z}")
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    if k == 0:
        lo = 0.0
    if k == n:
        hi = 1.0
    return (lo, hi)
