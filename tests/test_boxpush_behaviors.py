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
