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


def test_disk_cache_returns_the_same_arrays_and_rebuilds_when_damaged(store):
    from polybot.data import loader

    rng = np.random.default_rng(1)
    ep = store.add(make_episode(rng, seed=3, length=6))
    loader.clear_cache()
    plain = load_arrays(store, cameras=("wrist", "exterior"), use_cache=False, disk_cache=False)
    first = load_arrays(store, cameras=("wrist", "exterior"), use_cache=False)  # fills the disk cache
    folder = loader.disk_cache_dir(store, store.meta(ep))
    assert (folder / "wrist.npy").exists()
    (folder / "wrist.npy").write_bytes(b"not an array")  # a damaged cache entry is rebuilt
    again = load_arrays(store, cameras=("wrist", "exterior"), use_cache=False)
    for arrays in (first, again):
        np.testing.assert_array_equal(arrays.images["wrist"], plain.images["wrist"])
        np.testing.assert_array_equal(arrays.images["exterior"], plain.images["exterior"])
        np.testing.assert_array_equal(arrays.lowdim["action"], plain.lowdim["action"])
    assert store.verify().ok  # the cache is not part of the dataset
    assert loader.clear_disk_cache(store) > 0 and not folder.exists()
