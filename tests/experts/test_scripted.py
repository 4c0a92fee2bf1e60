"""Scripted experts: succeed on a sample, act only through step(), record fixed states."""

import numpy as np
import pytest

import polybot
from polybot.experts import ScriptedExpert, collect_episode
from polybot.sim.tasks import all_variants

COMBOS = [(v.task, v.variant) for v in all_variants()]


@pytest.mark.slow
@pytest.mark.parametrize("task,variant", COMBOS)
def test_expert_succeeds_on_a_sample(robot, task, variant):
    env = polybot.make_env(robot, task=task, variant=variant, background=1)
    successes = [collect_episode(env, seed).meta.success for seed in (3, 4)]
    # ≥ 90% is the measured rate over 30 seeds (docs/BENCHMARKS.md); a 2-seed sample may
    # contain one miss, never two.
    assert sum(successes) >= 1, successes


def test_expert_acts_only_through_step():
    env = polybot.make_env("widowx", task="pick_place", seed=0)
    calls = []
    real_step = env.step

    def counting_step(action):
        calls.append(np.array(action))
        return real_step(action)

    env.step = counting_step  # type: ignore[method-assign]
    episode = collect_episode(env, seed=0)
    assert len(calls) == episode.meta.length
    # No physics ran outside step(): simulated time is exactly steps / hz.
    assert env.data.time == pytest.approx(len(calls) / env.hz, abs=1e-9)
    assert all(np.all(np.abs(a) <= 1.0) and a.shape == (7,) for a in calls)


def test_fixed_states_are_the_subtask_events():
    env = polybot.make_env("franka", task="pick_place", seed=0)
    episode = collect_episode(env, seed=2)
    assert episode.meta.success
    grasp, place = episode.meta.fixed_states
    assert 0 < grasp < place <= episode.meta.length
    grip = episode.observation_array("gripper")
    assert grip[grasp] > 0.5 and grip[0] < 0.05  # holding at the grasp fixed state, open at start
    z = episode.observation_array("ee_pose")[:, 2]
    assert z[grasp] > z[grasp - 8 : grasp].min()  # the grasp event fires on the way up


def test_demonstrations_vary_like_teleoperation():
    env = polybot.make_env("sawyer", task="pick_place")
    a = collect_episode(env, seed=1, layout=0)
    b = collect_episode(env, seed=2, layout=0)
    # Same start layout, different seeds: different paths and lengths of a noisy operator.
    n = min(a.meta.length, b.meta.length)
    assert not np.allclose(a.action[:n], b.action[:n])


def test_expert_refuses_the_bare_workcell():
    from polybot.errors import InvalidArgumentError

    env = polybot.make_env("franka")
    env.reset()
    with pytest.raises(InvalidArgumentError, match="pick_place and shelf"):
        ScriptedExpert(env, np.random.default_rng(0))
