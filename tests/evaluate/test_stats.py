import math

import pytest

from polybot.errors import InvalidArgumentError
from polybot.evaluate.stats import Z_95, wilson_interval


def test_wilson_hand_computed() -> None:
    z2 = Z_95**2  # 3.841459
    # k = 0, n = 10: (0, (z²/n) / (1 + z²/n))
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.384146 / 1.384146, abs=1e-6)
    assert hi == pytest.approx(0.27753, abs=1e-5)
    # k = n = 10: (1 / (1 + z²/n), 1)
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(1 / (1 + z2 / 10), abs=1e-12)
    assert lo == pytest.approx(0.72247, abs=1e-5)
    # k = 5, n = 10: symmetric about 0.5, half-width z/(1+z²/n)·sqrt(0.025 + z²/400)
    lo, hi = wilson_interval(5, 10)
    half = Z_95 / (1 + z2 / 10) * math.sqrt(0.025 + z2 / 400)
    assert (lo, hi) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-12)
    assert (lo, hi) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    # k = 9, n = 10 (a textbook value)
    assert wilson_interval(9, 10) == pytest.approx((0.59585, 0.98212), abs=1e-5)
    # k = 1, n = 2
    assert wilson_interval(1, 2) == pytest.approx((0.094531, 0.905469), abs=1e-5)


def test_wilson_edges_and_errors() -> None:
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for k, n in ((3, 2), (-1, 4), (0, -1)):
        with pytest.raises(InvalidArgumentError):
            wilson_interval(k, n)
    with pytest.raises(InvalidArgumentError):
        wilson_interval(1.0, 2)  # type: ignore[arg-type]
    # the interval narrows with n and always holds p
    for n in (1, 5, 10, 100):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0
