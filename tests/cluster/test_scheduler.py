"""haptic_bringup.cluster.run_items on small actors of the test cluster (no robot stack):
items dealt round-robin in order, each reported once, a failing stack's items re-dealt to
the others, and a stack lost in an earlier call never dealt to again (refine_cluster calls it
once per batch)."""

from __future__ import annotations

import sys

import pytest
from haptic_bringup.cluster import Stack, run_items


class Worker:
    """Doubles numbers; fails on the ones it is told to (as a stack whose graph died)."""

    def __init__(self, fails_on: tuple[int, ...] = ()) -> None:
        self.fails_on, self.seen = fails_on, []

    def work(self, x: int) -> int:
        if x in self.fails_on:
            raise RuntimeError(f"StackFailure: lost on {x}")
        self.seen.append(x)
        return 2 * x

    def history(self) -> list[int]:
        return self.seen

    def glances_done(self) -> int:
        return 0


@pytest.fixture
def actors(ray_cluster):
    import ray
    from haptic_common.ray_cluster import connect

    connect(ray_cluster.address)
    # the workers cannot import this test module: send the class by value
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    cls = ray.remote(num_cpus=0)(Worker)
    made = []

    def make(k: int, fails_on: tuple[int, ...] = ()) -> Stack:
        s = Stack(k, cls.remote(fails_on), info={"host": f"h{k}", "graph_log": f"log{k}"})
        made.append(s)
        return s

    yield make
    for s in made:
        ray.kill(s.actor)


def _run(stacks, items):
    got, said = {}, []

    def on_result(item, result) -> None:
        assert item not in got  # once per item
        got[item] = result

    code = run_items(stacks, items, lambda a, x: a.work.remote(x), on_result, len(items),
                     "item", "test", log=said.append, progress=False)
    return code, got, said


def test_items_are_dealt_round_robin_and_a_lost_stacks_go_to_the_others(actors) -> None:
    import ray

    a, b = actors(0), actors(1)
    code, got, said = _run([a, b], list(range(6)))
    assert code == 0 and got == {x: 2 * x for x in range(6)} and not said, said
    assert ray.get(a.actor.history.remote()) == [0, 2, 4]  # the local `todo[k::n]` deal
    assert ray.get(b.actor.history.remote()) == [1, 3, 5]

    c, d = actors(2, fails_on=(8,)), actors(3)
    code, got, said = _run([c, d], list(range(6, 12)))  # c: 6, 8 (fails), 10
    assert code == 0 and got == {x: 2 * x for x in range(6, 12)}
    assert c.dead and len(said) == 1 and "robot stack 2 on h2 (log log2) lost" in said[0]
    assert "2 item(s) go to the 1 stack(s) left" in said[0]  # 8 and 10
    assert ray.get(d.actor.history.remote()) == [7, 9, 11, 8, 10]
    # the next call (refine_cluster's next batch) deals to the live stack only
    code, got, said = _run([c, d], [20, 21, 22])
    assert code == 0 and got == {20: 40, 21: 42, 22: 44} and not said


def test_with_no_stack_left_the_run_stops_and_says_so(actors) -> None:
    e = actors(4, fails_on=(1,))
    code, got, said = _run([e], [0, 1, 2])
    assert code == 1 and got == {0: 0} and "every robot stack is lost" in said[-1]
    code, got, said = _run([e], [3])
    assert code == 1 and got == {} and "no robot stack is left" in said[-1]
