"""L-ALLIANCE: the monitors, the parameter updates of §5, and improvement over trials."""

from __future__ import annotations

import math

import pytest

from alliance_net.core.learning import Learner, LearningParams, task_time
from alliance_net.core.motivation import MotivationCore
from alliance_net.core.trace import RateKind
from alliance_net.testing.learning_trials import format_trials, run_trials
from tests.helpers import behavior_set, robot


def test_task_time_is_mean_plus_one_population_standard_deviation() -> None:
    assert task_time([10.0]) == 10.0
    assert task_time([8.0, 12.0]) == 12.0  # mean 10, σ 2
    assert task_time([1.0, 2.0, 3.0, 4.0]) == pytest.approx(2.5 + math.sqrt(1.25))
    with pytest.raises(ValueError):
        task_time([])


def params() -> object:
    return robot(
        behavior_set("x", delta_fast=2.0, delta_slow=1.0, phi=7.0, psi=9.0),
        behavior_set("y", delta_fast=2.0, delta_slow=1.0, phi=7.0, psi=9.0),
        behavior_set("z", delta_fast=2.0, delta_slow=1.0, phi=7.0, psi=9.0),
        name="me",
        teammates=("k",),
        theta=10.0,
    )


def learner(strict: bool = False) -> Learner:
    lp = LearningParams(trials=3, min_delay=2.0, max_delay=12.0, strict_categories=strict)
    lr = Learner(params(), lp)  # type: ignore[arg-type]
    # own times: x 10, y 20; teammate k: x 30, y 15; nobody knows z
    for robot_name, task, d in [
        ("me", "x", 10.0),
        ("me", "y", 20.0),
        ("k", "x", 30.0),
        ("k", "y", 15.0),
    ]:
        lr.record(robot_name, task, d)
    return lr


def test_no_knowledge_keeps_every_configured_value() -> None:
    rates = Learner(params()).rates()  # type: ignore[arg-type]
    for r in rates.values():
        assert (r.best, r.delta_fast_cat1, r.delta_fast_cat2, r.psi, r.phi) == (
            False,
            None,
            None,
            None,
            {},
        )


def test_parameter_updates_follow_section_5() -> None:
    rates = learner().rates()
    # high = 30, low = 10, scale = (12 - 2) / 20 = 0.5
    x, y, z = rates["x"], rates["y"], rates["z"]
    assert x.phi == {"k": 30.0} and x.delta_slow == {"k": 10.0 / 30.0}
    assert x.psi == 10.0 and y.psi == 20.0
    assert x.best and not y.best  # me 10 < k 30 on x; me 20 > k 15 on y
    assert x.delta_fast_cat1 == 10.0 / (12.0 - (10.0 - 10.0) * 0.5)  # longest first
    assert x.delta_fast_cat2 == 10.0 / (2.0 + (10.0 - 10.0) * 0.5)  # shortest first
    assert y.delta_fast_cat2 == 10.0 / (2.0 + (20.0 - 10.0) * 0.5)
    assert (z.psi, z.delta_fast_cat2, z.phi) == (None, None, {})


def test_strict_categories_put_category_1_before_category_2() -> None:
    rates = learner(strict=True).rates()
    mid = 7.0
    assert rates["x"].delta_fast_cat1 == 10.0 / (mid - 0.0)
    assert rates["y"].delta_fast_cat2 == 10.0 / (mid + 10.0 * 0.5 / 2.0)
    assert 10.0 / rates["x"].delta_fast_cat1 <= mid <= 10.0 / rates["y"].delta_fast_cat2


def test_category_1_applies_only_while_nobody_is_heard_on_the_task() -> None:
    lr = learner()
    core = MotivationCore(params())  # type: ignore[arg-type]
    core.apply_learned(lr.rates())
    fb = {"x": True}
    core.tick(0.0, fb)
    s = core.tick(1.0, fb).sets[0]
    assert (s.category, s.rate) == (1, 10.0 / 12.0)
    core.hear("k", "x", 1.5)
    core.tick(2.0, fb)
    s = core.tick(100.0, fb).sets[0]  # k's claim is older than φ = 30: fast, but category 2
    assert (s.rate_kind, s.category, s.rate) == (RateKind.FAST, 2, 10.0 / 2.0)


def test_learned_phi_and_delta_slow_replace_the_configured_ones() -> None:
    core = MotivationCore(params())  # type: ignore[arg-type]
    core.apply_learned(learner().rates())
    core.tick(0.0, {"y": True})
    core.hear("k", "y", 0.5)
    core.tick(1.0, {"y": True})
    s = core.tick(2.0, {"y": True}).sets[1]
    assert (s.rate_kind, s.rate) == (RateKind.SLOW, 10.0 / 15.0)
    s = core.tick(16.0, {"y": True}).sets[1]  # claim age 15.5 ≥ learned φ = 15
    assert s.rate_kind is RateKind.FAST


def test_only_solo_completions_make_trials() -> None:
    lr = Learner(params())  # type: ignore[arg-type]
    lr.started("k", "x", 0.0)
    assert lr.completed("x", 12.0) == ("k", 12.0)
    lr.started("k", "x", 20.0)
    lr.started("me", "x", 25.0)  # shared effort: not attributable
    assert lr.completed("x", 30.0) is None
    lr.started("k", "nope", 0.0)  # a task this robot has no behavior set for
    assert lr.completed("nope", 1.0) is None
    assert lr.knowledge().trials == {"k": {"x": [12.0]}}


def test_knowledge_round_trips_through_a_new_learner() -> None:
    lr = learner()
    again = Learner(params(), LearningParams(trials=3), lr.knowledge())  # type: ignore[arg-type]
    assert again.knowledge() == lr.knowledge()


@pytest.mark.slow
def test_the_team_specializes_and_gets_faster_over_trials() -> None:
    strict = run_trials(seeds=8, explore=10, exploit=4, strict_categories=True)
    paper = run_trials(seeds=8, explore=10, exploit=4, strict_categories=False)
    print("\nL-ALLIANCE with strict categories (extension):\n" + format_trials(strict))
    print("L-ALLIANCE with the paper's δ_fast formulas:\n" + format_trials(paper))
    first = strict[0]
    learned = strict[-4:]
    assert all(s.mean < 0.8 * first.mean for s in learned)
    assert sum(s.specialized for s in learned) >= 0.75 * sum(s.runs for s in learned)
    # Without knowledge the robots rarely find the best split by chance.
    assert first.specialized <= first.runs // 2
