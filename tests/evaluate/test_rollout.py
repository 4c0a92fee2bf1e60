import numpy as np
import pytest

from polybot.errors import InvalidArgumentError
from polybot.evaluate.rollout import RandomPolicy, evaluate_policy


def test_random_policy_reproducible() -> None:
    p = RandomPolicy(3)
    a = np.stack([p({}) for _ in range(4)])
    p.reset()
    b = np.stack([p({}) for _ in range(4)])
    assert np.array_equal(a, b) and a.shape == (4, 7) and np.all(np.abs(a) <= 1)


def test_random_rollout_two_layouts_with_frames() -> None:
    seen: list[int] = []
    res = evaluate_policy(RandomPolicy(0), "franka", "pick_place", "S1", layouts=[0, 1], max_steps=6, save_frames=True, progress=lambda r: seen.append(r.layout))
    assert (res.n, res.robot, res.variant) == (2, "franka", "S1")
    assert 0 <= res.k <= 2 and res.success_rate == res.k / 2
    assert 0.0 <= res.interval[0] <= res.success_rate <= res.interval[1] <= 1.0
    assert [r.layout for r in res.per_layout] == [0, 1] == seen
    assert all(r.steps <= 6 for r in res.per_layout)
    assert res.frames is not None
    for cam in ("wrist", "exterior"):
        assert len(res.frames[cam]) == 2
        f = res.frames[cam][0]
        assert f.dtype == np.uint8 and f.shape == (res.per_layout[0].steps + 1, 64, 64, 3)
    d = res.to_dict()
    assert "frames" not in d and d["n"] == 2


def test_same_layouts_same_start() -> None:
    """The fixed layouts are fixed: a zero policy's frames repeat exactly."""
    zero = lambda obs: np.zeros(7)  # noqa: E731
    a = evaluate_policy(zero, "widowx", "shelf", "S4", layouts=[3], max_steps=2, save_frames=True)
    b = evaluate_policy(zero, "widowx", "shelf", "S4", layouts=[3], max_steps=2, save_frames=True)
    assert a.frames is not None and b.frames is not None
    assert np.array_equal(a.frames["wrist"][0], b.frames["wrist"][0])


def test_bad_policy_and_steps() -> None:
    with pytest.raises(InvalidArgumentError):
        evaluate_policy(object(), "franka", "pick_place", None, layouts=[0], max_steps=1)
    with pytest.raises(InvalidArgumentError):
        evaluate_policy(RandomPolicy(), "franka", "pick_place", None, layouts=[0], max_steps=0)
