"""The box pushing behavior sets' sensory feedback, tick by tick, from hand-made contexts."""

from __future__ import annotations

from typing import Any

from alliance_net.messages import Pose, SensorFrame
from robot_agent.behavior import Context
from robot_agent.boxpush import GenghisPush, GoHome, R2Push


def ctx(
    now: float, shared: dict[str, Any], end: str, events: list[Any] | None = None, tick: int = 0
) -> Context:
    frame = SensorFrame(
        robot="g",
        seq=tick,
        sim_time=now,
        pose=Pose(1.6, 2.0, 0.0),
        bump=(True, False, False, False),
    )
    return Context(
        robot="g",
        now=now,
        frame=frame,
        ir={"whisker:left": 0.02, "whisker:right": 0.02},
        shared=shared,
        args={"end": end},
        emit=lambda _k, _d: None,
        heard=lambda _t, _w: [],
        tick=tick,
        events=events or [],
    )


def test_r2_sets_follow_the_last_pushed_end() -> None:
    shared: dict[str, Any] = {}
    left = R2Push("push-left", "push-left", {"end": "left"})
    right = R2Push("push-right", "push-right", {"end": "right"})
    c = ctx(0.0, shared, "left", tick=1)
    assert (left.applicable(c), right.applicable(c)) == (
        True,
        False,
    )  # "the right end was just pushed"
    c = ctx(1.0, shared, "left", events=[(1.0, "r2-right", "pushed", {"end": "left"})], tick=2)
    assert (left.applicable(c), right.applicable(c)) == (False, True)


def test_genghis_pushes_while_a_teammate_pushes_the_other_end_and_goes_home_when_alone() -> None:
    shared: dict[str, Any] = {}
    push = GenghisPush("push", "push-right", {"end": "right", "push_time": 4.0})
    home = GoHome("go-home", "go-home", {"lonely_after": 20.0})
    c = ctx(0.0, shared, "right", tick=1)
    assert (push.applicable(c), home.applicable(c)) == (True, False)
    # a teammate pushes the left end at t = 10: Genghis-II's push is applicable again
    shared["last_pushed"] = "right"
    c = ctx(10.0, shared, "right", events=[(10.0, "r2-left", "pushed", {"end": "left"})], tick=2)
    assert (push.applicable(c), home.applicable(c)) == (True, False)
    # nobody pushes the other end for longer than lonely_after: go home
    shared["last_pushed"] = "right"
    c = ctx(31.0, shared, "right", tick=3)
    assert (push.applicable(c), home.applicable(c)) == (False, True)
    home.activate(c)
    assert home.step(ctx(32.0, shared, "right", tick=4)).left < 0  # backs away from the box


def _at(now: float, shared: dict[str, Any], x: float, y: float, tick: int) -> Context:
    frame = SensorFrame(robot="r", seq=tick, sim_time=now, pose=Pose(x, y, 0.0))
    return Context(
        robot="r",
        now=now,
        frame=frame,
        ir={},
        shared=shared,
        args={"end": "left", "push_heading": 0.0},
        emit=lambda _k, _d: None,
        heard=lambda _t, _w: [],
        tick=tick,
        events=[],
    )


def test_the_here_and_far_sets_of_an_end_do_not_flicker_at_the_edge_of_its_spot() -> None:
    """A robot standing on the edge of its pushing spot, its position noisy: once it has
    been at the spot, the push-here set stays applicable and the push-far set does not (each
    flip would zero both motivations). Coming from outside it needs to be clearly in."""
    shared: dict[str, Any] = {}
    here = R2Push("push-left", "push-left", {"end": "left", "where": "here", "slack": 0.22})
    far = R2Push("push-left-far", "push-left", {"end": "left", "where": "far", "slack": 0.22})
    # the start: at the left end's spot, the right end "just pushed", so left is needed
    c = _at(0.0, shared, 2.3, 3.0, tick=1)
    assert (here.applicable(c), far.applicable(c)) == (True, False)
    answers = set()
    for tick in range(2, 40):  # 0.20 to 0.24 m to the side of the spot: over the edge
        side = 0.22 + (0.02 if tick % 2 else -0.02)
        c = _at(tick * 0.1, shared, 2.3, 3.0 - side, tick=tick)
        answers.add((here.applicable(c), far.applicable(c)))
    assert answers == {(True, False)}
    # clearly away: far; back to the edge (just outside): still far
    c = _at(5.0, shared, 2.3, 3.0 - 0.5, tick=50)
    assert (here.applicable(c), far.applicable(c)) == (False, True)
    c = _at(5.1, shared, 2.3, 3.0 - 0.24, tick=51)
    assert (here.applicable(c), far.applicable(c)) == (False, True)
    c = _at(5.2, shared, 2.3, 3.0 - 0.1, tick=52)
    assert (here.applicable(c), far.applicable(c)) == (True, False)
