import pytest

from polybot.errors import UnknownNameError
from polybot.evaluate.methods import METHODS, Budget, DataQuery, get_method, resolve

TARGET = "franka"
OTHERS = {"widowx", "sawyer"}


def test_registry_is_data() -> None:
    assert set(METHODS) == {"polybot", "no_contrastive", "naive_multi_robot", "single_robot", "contrastive_blocking"}
    with pytest.raises(UnknownNameError) as e:
        get_method("polybot2")
    for name in METHODS:
        assert name in str(e.value)


@pytest.mark.parametrize("scenario", ["S1", "S4"])
def test_polybot_queries(scenario: str) -> None:
    family = "pick_place" if scenario == "S1" else "shelf"
    few = resolve("polybot", TARGET, scenario, "few_shot")
    roles = {p.role: p for p in few.query.parts}
    assert set(roles["shared"].robots) == {TARGET} | OTHERS and roles["shared"].variant is None and roles["shared"].task == family
    assert set(roles["target_other"].robots) == OTHERS and roles["target_other"].variant == scenario
    assert roles["few_shot"].robots == (TARGET,) and roles["few_shot"].limit == 5
    assert few.contrastive is not None and few.bc.camera == "wrist" and not few.bc.shared_head
    assert f"{family}/{scenario}" in few.bc.tasks and set(few.bc.robots) == {TARGET} | OTHERS
    zero = resolve("polybot", TARGET, scenario, "zero_shot")
    assert not zero.query.part("few_shot")
    assert all(TARGET not in p.robots for p in zero.query.parts if p.variant == scenario)  # no target-robot target demos
    assert f"{family}/{scenario}" in zero.bc.tasks  # the target task still has its one-hot slot


def test_baselines() -> None:
    single = resolve("single_robot", TARGET, "S2", "few_shot")
    assert single.query.robots == (TARGET,) and single.bc.robots == (TARGET,)
    assert single.contrastive is None
    naive = resolve("naive_multi_robot", TARGET, "S2", "few_shot")
    assert naive.bc.camera == "exterior" and naive.contrastive is None and len(naive.query.robots) == 3
    noc = resolve("no_contrastive", TARGET, "S2", "few_shot")
    assert noc.contrastive is None and noc.bc.camera == "wrist" and noc.query == resolve("polybot", TARGET, "S2", "few_shot").query
    blk = resolve("contrastive_blocking", TARGET, "S5", "few_shot", Budget(max_steps=100))
    assert blk.bc.shared_head and blk.contrastive is not None and blk.controller == "blocking"
    assert blk.block_n and blk.speed_scale == blk.block_n and blk.max_steps == -(-100 // blk.block_n)


def test_query_round_trip() -> None:
    q = resolve("polybot", "sawyer", "S3", "few_shot").query
    assert DataQuery.from_dict(q.to_dict()) == q and DataQuery.from_dict(q.to_dict()).digest() == q.digest()


def test_queries_resolve_on_store(tiny_store_dir) -> None:
    from polybot.data import DatasetStore

    with DatasetStore(tiny_store_dir) as store:
        few = resolve("polybot", TARGET, "S1", "few_shot").query.resolve(store)
        target_own = [m for m in few if m.robot == TARGET and m.variant == "S1"]
        assert len(target_own) == 5
        assert {m.robot for m in few if m.variant == "S1"} == {TARGET} | OTHERS
        zero = resolve("polybot", TARGET, "S1", "zero_shot").query.resolve(store)
        assert not [m for m in zero if m.robot == TARGET and m.variant == "S1"]
        single = resolve("single_robot", TARGET, "S1", "few_shot").query.resolve(store)
        assert {m.robot for m in single} == {TARGET} and sum(m.variant == "S1" for m in single) == 5
