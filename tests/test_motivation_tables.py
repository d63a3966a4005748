"""Tick-by-tick tables, one per clause of the motivation formula (docs/model.md §3, §4).

Each table lists, per tick: the time, the sensory feedback, what was heard just before
the tick, and the motivation, rate and activity the core must report. Rates and dt are
chosen so every value is exact in binary floating point.
"""

from __future__ import annotations

from collections.abc import Sequence

import pytest

from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import TeammateParams
from alliance_net.core.trace import EndReason, RateKind, TickTrace
from alliance_net.errors import ConfigError
from tests.helpers import behavior_set, robot

# (time, feedback, heard before the tick as (teammate, time), motivation, rate kind, active)
Row = tuple[float, bool, Sequence[tuple[str, float]], float, RateKind, bool]


def play(core: MotivationCore, rows: Sequence[Row], name: str = "a") -> list[TickTrace]:
    task = core.params.behavior_set(name).task
    traces = []
    for t, fb, heard, m, kind, active in rows:
        for mate, at in heard:
            core.hear(mate, task, at)
        trace = core.tick(t, {name: fb})
        s = next(x for x in trace.sets if x.name == name)
        assert (t, s.motivation, s.rate_kind, s.active) == (t, m, kind, active), trace
        traces.append(trace)
    return traces


F, S, N = RateKind.FAST, RateKind.SLOW, RateKind.NONE


def test_fast_growth_reaches_theta_after_theta_over_delta_fast() -> None:
    core = MotivationCore(robot(behavior_set(delta_fast=2.0), theta=10.0))
    traces = play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, (), 2.0, F, False),
            (2, True, (), 4.0, F, False),
            (3, True, (), 6.0, F, False),
            (4, True, (), 8.0, F, False),
            (5, True, (), 10.0, F, True),  # θ / δ_fast = 5
            (6, True, (), 12.0, F, True),
        ],
    )
    assert [t.activated for t in traces] == [None] * 5 + ["a", None]
    assert traces[5].now == 10.0 / 2.0


def test_a_teammates_claim_slows_growth_to_its_delta_slow() -> None:
    bs = behavior_set(
        delta_fast=2.0, delta_slow=1.0, teammates={"r3": TeammateParams(delta_slow=0.5)}
    )
    core = MotivationCore(robot(bs))
    traces = play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, (), 2.0, F, False),
            (2, True, (), 4.0, F, False),
            (3, True, [("r2", 2.5)], 0.0, S, False),  # first claim by r2: reset
            (4, True, (), 1.0, S, False),  # δ_slow(r2) = 1
            (5, True, (), 2.0, S, False),
            (6, True, [("r3", 5.5)], 0.0, S, False),  # r3's first claim resets too
            (7, True, (), 0.5, S, False),  # min(δ_slow(r2), δ_slow(r3)) = 0.5
            (8, True, (), 1.0, S, False),
        ],
    )
    assert traces[4].sets[0].rate_from == "r2"
    assert traces[7].sets[0].rate_from == "r3"
    assert traces[7].sets[0].qualifying == ("r2", "r3")


def test_growth_turns_fast_after_phi_of_the_claim() -> None:
    core = MotivationCore(robot(behavior_set(phi=3.0)))
    every_second = [[("r2", float(t))] for t in range(8)]
    play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, every_second[1], 0.0, S, False),  # first claim: reset, age 0
            (2, True, every_second[2], 1.0, S, False),  # age 1 < φ
            (3, True, every_second[3], 2.0, S, False),  # age 2 < φ
            (4, True, every_second[4], 4.0, F, False),  # age 3 = φ: no longer slows
            (5, True, every_second[5], 6.0, F, False),
        ],
    )


def test_growth_turns_fast_after_tau_of_silence() -> None:
    core = MotivationCore(robot(behavior_set(), tau=2.5))
    traces = play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, [("r2", 0.5)], 0.0, S, False),
            (2, True, (), 1.0, S, False),  # silent 1.5 ≤ τ
            (3, True, (), 2.0, S, False),  # silent 2.5 ≤ τ
            (4, True, (), 4.0, F, False),  # silent 3.5 > τ: the claim is over
        ],
    )
    assert traces[4].sets[0].qualifying == ()
    assert core.claim_count() == 1  # only the reset mark of this need cycle remains


def test_reset_fires_once_per_teammate_per_need_cycle() -> None:
    core = MotivationCore(robot(behavior_set(), tau=1.0))
    traces = play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, (), 2.0, F, False),
            (2, True, [("r2", 1.5)], 0.0, S, False),  # reset
            (3, True, (), 2.0, F, False),  # silent > τ
            (4, True, [("r2", 3.5)], 3.0, S, False),  # claims again: no second reset
            (5, True, (), 5.0, F, False),
            (6, False, (), 0.0, N, False),  # need cycle ends
            (7, True, (), 2.0, F, False),  # new need cycle
            (8, True, [("r2", 7.5)], 0.0, S, False),  # reset again, once in this cycle
        ],
    )
    assert [t.sets[0].reset_by for t in traces] == [
        (),
        (),
        ("r2",),
        (),
        (),
        (),
        (),
        (),
        ("r2",),
    ]
    assert [t.sets[0].need_cycle for t in traces] == [1, 1, 1, 1, 1, 1, 1, 2, 2]


def test_reset_never_touches_the_active_set() -> None:
    core = MotivationCore(robot(behavior_set(delta_fast=10.0)))
    traces = play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, (), 10.0, F, True),
            (2, True, [("r2", 1.5)], 11.0, S, True),  # R3: no reset while active
            (3, True, (), 12.0, S, True),
        ],
    )
    assert traces[2].sets[0].reset_by == ()


def test_acquiescence_after_psi_when_a_teammate_claims_the_task() -> None:
    core = MotivationCore(robot(behavior_set(delta_fast=10.0, psi=3.0, lambda_=6.0)))
    traces = play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, (), 10.0, F, True),
            (2, True, [("r2", 2.0)], 11.0, S, True),
            (3, True, (), 12.0, S, True),
            (4, True, (), 13.0, S, True),  # active for 3: not longer than ψ
            (5, True, (), 0.0, S, False),  # active for 4 > ψ with r2 on the task
            (6, True, (), 1.0, S, False),
        ],
    )
    assert traces[5].deactivated == "a"
    assert traces[5].end_reason is EndReason.ACQUIESCE_PSI
    assert traces[5].sets[0].acquiescence is EndReason.ACQUIESCE_PSI


def test_acquiescence_after_lambda_regardless() -> None:
    core = MotivationCore(robot(behavior_set(delta_fast=10.0, psi=3.0, lambda_=6.0)))
    rows: list[Row] = [(0, True, (), 0.0, F, False)]
    rows += [(t, True, (), 10.0 * t, F, True) for t in range(1, 8)]  # alone: ψ does not apply
    rows += [(8, True, (), 0.0, F, False)]  # active for 7 > λ
    traces = play(core, rows)
    assert traces[-1].end_reason is EndReason.ACQUIESCE_LAMBDA


def test_sensory_feedback_zero_zeroes_the_motivation() -> None:
    core = MotivationCore(robot(behavior_set(delta_fast=2.0)))
    traces = play(
        core,
        [
            (0, True, (), 0.0, F, False),
            (1, True, (), 2.0, F, False),
            (2, True, (), 4.0, F, False),
            (3, False, (), 0.0, N, False),
            (4, True, (), 2.0, F, False),
            (5, True, (), 4.0, F, False),
            (6, True, (), 6.0, F, False),
            (7, True, (), 8.0, F, False),
            (8, True, (), 10.0, F, True),
            (9, False, (), 0.0, N, False),  # the task is done: the active set ends
        ],
    )
    assert traces[-1].end_reason is EndReason.FEEDBACK
    assert traces[-1].deactivated == "a"


def test_never_two_active_sets() -> None:
    core = MotivationCore(robot(behavior_set("a"), behavior_set("b")))
    both = {"a": True, "b": True}
    ms = []
    for t in range(7):
        trace = core.tick(float(t), both)
        ms.append((trace.active, trace.sets[0].motivation, trace.sets[1].motivation))
    assert ms[4] == (None, 8.0, 8.0)
    assert ms[5] == ("a", 10.0, 0.0)  # tie: declaration order wins, b inhibited at once
    assert ms[6] == ("a", 12.0, 0.0)
    trace = core.tick(7.0, {"a": False, "b": True})
    assert (trace.deactivated, trace.active) == ("a", None)
    assert trace.sets[1].motivation == 2.0  # no longer suppressed


def test_the_higher_motivation_wins_a_simultaneous_crossing() -> None:
    core = MotivationCore(
        robot(behavior_set("a", delta_fast=2.0), behavior_set("b", delta_fast=4.0))
    )
    trace = core.tick(0.0, {"a": True, "b": True})
    trace = core.tick(3.0, {"a": True, "b": True})
    assert trace.active == "b"
    assert [s.motivation for s in trace.sets] == [0.0, 12.0]


def test_two_behavior_sets_may_serve_one_task() -> None:
    params = robot(
        behavior_set("methodical", "find", delta_fast=2.0),
        behavior_set("wander", "find", delta_fast=4.0, delta_slow=0.5),
    )
    core = MotivationCore(params)
    fb = {"methodical": True, "wander": True}
    core.tick(0.0, fb)
    core.tick(1.0, fb)
    core.hear("r2", "find", 1.5)
    trace = core.tick(2.0, fb)
    assert [s.reset_by for s in trace.sets] == [("r2",), ("r2",)]
    trace = core.tick(3.0, fb)
    assert [(s.motivation, s.rate_kind) for s in trace.sets] == [(1.0, S), (0.5, S)]


def test_broadcasts_about_other_tasks_and_own_echo_are_ignored() -> None:
    core = MotivationCore(robot(behavior_set("a")))
    core.tick(0.0, {"a": True})
    core.hear("r2", "unrelated", 0.5)
    core.hear("r1", "a", 0.5)
    trace = core.tick(1.0, {"a": True})
    assert (trace.sets[0].motivation, trace.sets[0].rate_kind) == (2.0, F)


def test_time_may_not_go_backwards() -> None:
    core = MotivationCore(robot())
    core.tick(5.0, {"a": True})
    with pytest.raises(ValueError, match="backwards"):
        core.tick(4.0, {"a": True})


def test_a_claim_through_a_named_behavior_set_uses_that_sets_delta_slow_and_phi() -> None:
    # r2 first claims the task through "far" (δ_slow 0.5, φ 4), later through "near" (the
    # set's defaults, δ_slow 1): the rate follows what the broadcast says r2 is doing.
    bs = behavior_set(claims_via={"far": TeammateParams(delta_slow=0.5, phi=4.0)}, phi=100.0)
    core = MotivationCore(robot(bs))
    task = core.params.behavior_set("a").task
    rows = [  # (time, via heard just before the tick or None, motivation, rate kind)
        (0, None, 0.0, F),
        (1, "far", 0.0, S),  # first claim: reset
        (2, "far", 0.5, S),
        (3, "far", 1.0, S),
        (4, "far", 1.5, S),
        (5, "far", 3.5, F),  # age 4.5 > φ through "far": no longer slows
        (6, "near", 4.5, S),  # now through "near": φ 100, δ_slow 1
        (7, "near", 5.5, S),
    ]
    for t, via, m, kind in rows:
        if via is not None:
            core.hear("r2", task, t - 0.5, via=via)
        s = core.tick(float(t), {"a": True}).sets[0]
        assert (t, s.motivation, s.rate_kind) == (t, m, kind)


def test_a_claims_via_delta_slow_must_stay_below_delta_fast() -> None:
    bs = behavior_set(claims_via={"far": TeammateParams(delta_slow=5.0)})
    with pytest.raises(ConfigError, match=r"claims_via\.far\.delta_slow"):
        MotivationCore(robot(bs))
