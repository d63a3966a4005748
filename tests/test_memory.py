"""Memory is bounded by what the τ and φ windows need, whatever the mission's length."""

from __future__ import annotations

import random

from alliance_net.core.learning import Learner, LearningParams
from alliance_net.core.motivation import MotivationCore
from tests.helpers import behavior_set, robot


def test_long_mission_with_many_teammates_keeps_bounded_state() -> None:
    mates = tuple(f"r{i}" for i in range(2, 102))  # 100 teammates
    sets = [behavior_set(f"s{j}", delta_fast=2.0, delta_slow=1.0) for j in range(5)]
    core = MotivationCore(robot(*sets, teammates=mates, tau=3.0))
    rng = random.Random(7)
    sizes = []
    for step in range(20_000):  # 10,000 s at 2 Hz, every task recurring
        t = step * 0.5
        for _ in range(5):
            core.hear(rng.choice(mates), f"s{rng.randrange(5)}", t)
        fb = {f"s{j}": (step // (20 + j)) % 2 == 0 for j in range(5)}
        core.tick(t, fb)
        sizes.append(core.claim_count())
    bound = len(mates) * len(sets) * 2  # a claim and a reset mark per (teammate, set)
    assert max(sizes) <= bound
    # the state does not creep up: the last quarter is no larger than the first
    quarter = len(sizes) // 4
    assert max(sizes[-quarter:]) <= max(sizes[:quarter]) + len(sets) * 10


def test_teammate_churn_does_not_accumulate() -> None:
    core = MotivationCore(robot(behavior_set("a"), tau=2.0))
    for cycle in range(2_000):  # a new teammate id in every need cycle
        t0 = cycle * 10.0
        core.tick(t0, {"a": False})
        core.tick(t0 + 1.0, {"a": True})
        core.hear(f"newcomer{cycle}", "a", t0 + 1.5)
        core.tick(t0 + 2.0, {"a": True})
    assert core.claim_count() <= 2


def test_learner_keeps_only_the_last_n_trials() -> None:
    params = robot(behavior_set("a"), behavior_set("b"), teammates=("r2",))
    learner = Learner(params, LearningParams(trials=4))
    for i in range(10_000):
        learner.started("r2", "a", float(i))
        learner.completed("a", i + 0.5)
        learner.record("r1", "b", 1.0 + i % 3)
    k = learner.knowledge()
    assert len(k.trials["r2"]["a"]) == 4
    assert len(k.trials["r1"]["b"]) == 4
