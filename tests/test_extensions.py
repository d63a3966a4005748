"""Extensions R4 (tie-break) and R5 (fast death notice): off is the paper, on differs."""

from __future__ import annotations

from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import Extensions
from alliance_net.core.trace import EndReason
from alliance_net.testing.abstract_team import AbstractTeam, Robot, Settings, Task
from tests.helpers import behavior_set, robot


def pair(ext: Extensions) -> tuple[MotivationCore, MotivationCore]:
    bs = behavior_set("a", delta_fast=2.0, psi=4.0)
    r1 = MotivationCore(robot(bs, name="r1", teammates=("r2",), tau=2.0, extensions=ext))
    r2 = MotivationCore(robot(bs, name="r2", teammates=("r1",), tau=2.0, extensions=ext))
    return r1, r2


def run_simultaneous_claim(ext: Extensions) -> list[tuple[float, str | None, str | None]]:
    """Both robots activate task a at t=5 and hear each other; who holds it afterwards?"""
    r1, r2 = pair(ext)
    out = []
    for step in range(0, 13):
        t = float(step)
        a1 = r1.tick(t, {"a": True})
        a2 = r2.tick(t, {"a": True})
        out.append((t, a1.active, a2.active))
        if a1.active:
            r2.hear("r1", "a", t, r1.active_since)
        if a2.active:
            r1.hear("r2", "a", t, r2.active_since)
    return out


def test_without_tie_break_simultaneous_claims_last_until_psi() -> None:
    held = run_simultaneous_claim(Extensions())
    assert held[5] == (5.0, "a", "a")
    assert held[9] == (9.0, "a", "a")  # active for 4 = ψ: both still on it
    assert held[10] == (10.0, None, None)  # both acquiesce after ψ: the paper's resolution


def test_tie_break_makes_the_later_or_larger_id_yield_at_once() -> None:
    held = run_simultaneous_claim(Extensions(tie_break=True))
    assert held[5] == (5.0, "a", "a")
    assert held[6] == (6.0, "a", None)  # equal activation times: r2 (larger id) yields
    assert all(h[1] == "a" and h[2] is None for h in held[6:])


def test_tie_draw_makes_one_of_two_simultaneous_claimants_yield_at_once() -> None:
    held = run_simultaneous_claim(Extensions(tie_break=True, tie_draw=True))
    assert held[5] == (5.0, "a", "a")
    keeper = held[6][1] or held[6][2]
    assert keeper == "a" and (held[6][1] is None) != (held[6][2] is None)  # one yields
    assert all(h[1:] == held[6][1:] for h in held[6:])  # and the other keeps it


def test_exact_ties_do_not_always_go_to_the_same_robot() -> None:
    """Over many instants, each of two robots keeps some of the tasks both activated at
    once, and at every instant exactly one of them does."""
    from alliance_net.core.motivation import _draw

    wins = {"r1": 0, "r2": 0}
    for k in range(200):
        at = 0.1 * k
        order = sorted(["r1", "r2"], key=lambda r: _draw(r, "push-left", at))
        wins[order[0]] += 1
    assert min(wins.values()) > 60, wins


def test_tie_break_prefers_the_earlier_activation_over_the_id() -> None:
    bs = behavior_set("a", delta_fast=2.0, psi=4.0)
    ext = Extensions(tie_break=True)
    r1 = MotivationCore(robot(bs, name="r1", teammates=("r2",), extensions=ext))
    for t in range(6):
        r1.tick(float(t), {"a": True})
    assert r1.active == "a"
    r1.hear("r2", "a", 5.5, since=4.5)  # r2 activated before r1 did
    trace = r1.tick(6.0, {"a": True})
    assert trace.end_reason is EndReason.TIE_BREAK


def duplicated_seconds(ext: Extensions) -> float:
    tasks = [Task(f"t{i}", 20.0) for i in range(3)]
    robots = [Robot(f"r{i}", {t.name: 1.0 for t in tasks}) for i in range(3)]
    res = AbstractTeam(tasks, robots, Settings(extensions=ext, psi=8.0)).run(1000)
    assert not res.undone
    # seconds during which two or more robots held the same task
    dup = 0.0
    for i, a in enumerate(res.stints):
        for b in res.stints[i + 1 :]:
            if a.task == b.task and a.robot != b.robot:
                lo, hi = max(a.start, b.start), min(a.end or res.time, b.end or res.time)
                dup += max(0.0, hi - lo)
    return dup


def test_tie_break_reduces_duplicated_effort_of_identical_robots() -> None:
    paper = duplicated_seconds(Extensions())
    extended = duplicated_seconds(Extensions(tie_break=True))
    print(f"duplicated effort, identical robots: paper {paper:.1f} s, tie-break {extended:.1f} s")
    assert extended < paper


def takeover_time(ext: Extensions) -> float:
    """r2 claims, then dies at t=2 (its transport notice arrives at once); when does r1 act?"""
    bs = behavior_set("a", delta_fast=2.0, delta_slow=0.5)
    core = MotivationCore(robot(bs, tau=6.0, extensions=ext))
    for step in range(0, 200):
        t = step * 0.5
        if t <= 2.0:
            core.hear("r2", "a", t)  # r2 broadcasts at 2 Hz until it dies at t = 2
        if t == 2.0:
            core.depart("r2", t)
        if core.tick(t, {"a": True}).activated:
            return t
    raise AssertionError("never activated")


def test_fast_death_notice_shortens_the_takeover() -> None:
    paper = takeover_time(Extensions())
    extended = takeover_time(Extensions(fast_death_notice=True))
    # The need cycle starts at the first tick, so r2's first claim in it (t = 0.5) resets.
    # paper: slow (0.5/s) while r2 is silent for at most τ, to t = 8 (m = 3.75), then fast
    # (2/s) from 8.5: 3.75 + 7 × 1 ≥ θ = 10 at t = 11.5
    assert paper == 11.5
    # R5: slow to 1.5 (m = 0.5), fast from the 2.0 tick on: 0.5 + 10 × 1 ≥ θ at t = 6.5
    assert extended == 6.5
    print(f"takeover after teammate death: paper {paper} s, fast death notice {extended} s")


def test_departure_is_ignored_without_the_extension() -> None:
    core = MotivationCore(robot(behavior_set(), tau=6.0))
    core.hear("r2", "a", 0.0)
    core.depart("r2", 0.0)
    core.tick(0.0, {"a": True})
    assert core.tick(1.0, {"a": True}).sets[0].rate_from == "r2"


def test_tie_break_leaves_a_claim_made_long_before_to_psi() -> None:
    """R4 settles simultaneous claims only: a robot that takes up a task a teammate has
    held for a long while is not pushed off it at once (the paper's ψ decides)."""
    bs = behavior_set("a", delta_fast=2.0, psi=4.0)
    ext = Extensions(tie_break=True)
    r1 = MotivationCore(robot(bs, name="r1", teammates=("r2",), extensions=ext))
    for t in range(6):
        r1.tick(float(t), {"a": True})
    assert r1.active == "a"
    r1.hear("r2", "a", 5.5, since=-10.0)  # r2 has held the task since long before
    trace = r1.tick(6.0, {"a": True})
    assert trace.end_reason is None and r1.active == "a"
