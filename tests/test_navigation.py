"""The navigation helpers the missions' behavior sets share, tick by tick."""

from __future__ import annotations

from alliance_net.messages import Pose, SensorFrame
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES
from robot_agent.behavior import Blackboard, Context
from robot_agent.navigation import Navigator


def at(now: float, n: int, ir: dict[str, float], heading: float = 0.0) -> Context:
    """Tick ``n`` of an R-2 at the origin facing ``heading`` (rad), seeing ``ir``."""
    frame = SensorFrame(robot="r0", seq=n, sim_time=now, pose=Pose(0.0, 0.0, heading))
    return Context(
        robot="r0",
        now=now,
        frame=frame,
        ir=ir,
        body=BUILTIN_BODY_TYPES["R-2"],
        board=Blackboard(),
        args={},
        emit=lambda _k, _d: None,
        heard=lambda _t, _w: [],
        tick=n,
    )


def test_a_detour_turns_while_something_is_close_ahead_then_drives_straight_past_it() -> None:
    """Arcing for the whole detour, a robot whose point lay beyond a small object came round
    to face the object again, detour after detour: it turns away while the object is close
    ahead, then goes straight on until the detour is over, and only then steers for the
    point again."""
    nav = Navigator(detour=2.0)
    target = (2.0, -0.2)  # ahead, a little to the right
    blocked = {"front:right": 0.2}  # a small object ahead on the right
    first = nav.go(at(0.0, 1, blocked), target, 0.2)
    assert first.left < 0 < first.right  # turning in place to the left, away from it
    still = nav.go(at(0.3, 2, blocked, heading=0.3), target, 0.2)
    assert still.left < still.right  # still turning while it is close ahead
    clear = nav.go(at(0.6, 3, {}, heading=0.6), target, 0.2)
    assert clear.left == clear.right > 0  # straight on past it, not back round to it
    after = nav.go(at(2.1, 4, {}, heading=0.6), target, 0.2)
    assert after.left > after.right  # the detour over: steering right, for the point
