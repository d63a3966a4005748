"""The area watch mission's behavior set, tick by tick. The fleet runs of its scenarios,
thirty real processes in lockstep, are in tests/test_chaos.py."""

from __future__ import annotations

from alliance_net.messages import Pose, SensorFrame
from missions.area_watch.behaviors import Watch, WatchArea
from robot_agent.behavior import Context, Status
from robot_agent.mission import load_mission


def context(
    mission_robot: str, t: float, x: float, y: float, board: Watch, **kw: object
) -> Context:
    m = load_mission("area_watch")
    body = m.world.body_type(m.bodies[mission_robot])
    frame = SensorFrame(robot=mission_robot, sim_time=t, pose=Pose(x, y, 1.5708))
    emitted: list[tuple[str, dict[str, object]]] = kw.pop("emitted", [])  # type: ignore[assignment]
    return Context(
        robot=mission_robot,
        now=t,
        frame=frame,
        ir={},
        body=body,
        board=board,
        args={},
        emit=lambda kind, data: emitted.append((kind, data)),
        heard=lambda _task, _within: [],
        tick=1,
        events=kw.pop("events", []),  # type: ignore[arg-type]
    )


def a_set(area: str = "a1") -> WatchArea:
    args = {"area": area, "x0": 0.0, "y0": 3.6, "x1": 3.2, "y1": 7.2, "distance": 1.0}
    return WatchArea(f"watch-{area}", f"watch-{area}", args)


def test_an_area_a_teammate_reports_watched_is_no_longer_needed() -> None:
    board, s = Watch(), a_set()
    ctx = context("r0", 1.0, 1.6, 1.0, board)
    board.start(ctx)
    assert s.applicable(ctx)
    heard = [(0.9, "r5", "watched", {"areas": "a1,a4"})]
    ctx = context("r0", 1.1, 1.6, 1.0, board, events=heard)
    board.update(ctx)
    assert not s.applicable(ctx)
    assert board.remember() == {"watched": ["a1", "a4"]}  # kept across a restart


def test_a_watcher_goes_to_its_area_wanders_there_and_reports_from_inside() -> None:
    board, s = Watch(), a_set()
    emitted: list[tuple[str, dict[str, object]]] = []
    ctx = context("r0", 0.0, 1.6, 1.0, board, emitted=emitted)
    board.start(ctx)
    s.activate(ctx)
    outside = s.step(ctx)
    assert outside.status is Status.RUNNING and outside.command.left > 0  # on its way
    y, t, step = 5.0, 0.0, outside
    while step.status is Status.RUNNING and t < 60.0:  # driven 1 m inside, in strides
        t += 0.1
        y += 0.03
        step = s.step(context("r0", t, 1.6, min(y, 6.5), board, emitted=emitted))
    assert step.status is Status.DONE
    assert ("watched-a1", {"area": "a1"}) in emitted  # the report the world counts
    assert "a1" in board.watched
