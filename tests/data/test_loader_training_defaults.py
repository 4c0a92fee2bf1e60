"""Failed demonstrations stay in the store but out of training arrays by default."""

import numpy as np

from polybot.data import load_arrays

from dataset_synthetic import make_episode


def ids(arrays):
    return {m.id for m in arrays.metas}


def test_failed_demos_are_left_out_unless_asked_for(store):
    rng = np.random.default_rng(0)
    good = store.add(make_episode(rng, seed=1, success=True))
    bad = store.add(make_episode(rng, seed=2, success=False))
    assert {m.id for m in store.list()} == {good, bad}  # both kept, the failure flagged
    assert ids(load_arrays(store)) == {good}
    assert ids(load_arrays(store, {"robot": "franka"})) <= {good}
    assert ids(load_arrays(store, {"success": False})) == {bad}
    assert ids(load_arrays(store, successful_only=False)) == {good, bad}
    assert ids(load_arrays(store, [bad])) == {bad}  # explicit ids are honoured
