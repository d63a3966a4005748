"""The area watch mission's behavior set, tick by tick. The fleet runs of its scenarios,
thirty real processes in lockstep, are in tests/test_chaos.py."""

from __future__ import annotations

import tomllib
import warnings
from pathlib import Path
from typing import Any

import pytest

from alliance_net.errors import ConfigError
from alliance_net.messages import Pose, SensorFrame
from alliance_net.mission import mission_from_data
from missions.area_watch.behaviors import Watch, WatchArea, WatchAreaArgs
from robot_agent.arguments import ArgsDeprecationWarning, robot_args
from robot_agent.behavior import BEHAVIORS, Context, Status, blackboard_for
from robot_agent.mission import check_names, load_mission

MISSION_FILE = Path(__file__).parent.parent / "missions" / "area_watch" / "mission.toml"


def context(
    mission_robot: str, t: float, x: float, y: float, board: Watch, **kw: object
) -> Context[Watch]:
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


def test_the_mission_file_decodes_into_each_sets_struct() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", ArgsDeprecationWarning)
        m = load_mission("area_watch")
    classes = {s.name: BEHAVIORS[s.behavior] for s in m.sets_of("r7")}
    a = robot_args(m, "r7", classes, blackboard_for(classes))
    assert a.sets["watch-a3"] == WatchAreaArgs(
        area="a3", x0=6.4, y0=3.6, x1=9.6, y1=7.2, distance=5.0, speed=0.25
    )
    s = WatchArea("watch-a3", "watch-a3", a.sets["watch-a3"])
    assert (s.area, s.box, s.distance, s.speed) == ("a3", (6.4, 3.6, 9.6, 7.2), 5.0, 0.25)


def test_a_set_made_from_a_dict_gets_the_code_defaults_and_its_name_as_the_area() -> None:
    s = WatchArea("watch-b", "watch-b", {"x0": 0.0, "y0": 0.0, "x1": 3.0, "y1": "3"})
    assert (s.area, s.box, s.distance, s.speed) == ("watch-b", (0.0, 0.0, 3.0, 3.0), 5.0, 0.25)
    with pytest.raises(ValueError, match="x1"):
        WatchArea("watch-b", "watch-b", {"x0": 0.0, "y0": 0.0, "y1": 3.0})
    with pytest.raises(ValueError, match="too small"):
        WatchArea("watch-b", "watch-b", {"x0": 0.0, "y0": 0.0, "x1": 0.5, "y1": 3.0})


@pytest.mark.parametrize(
    ("key", "value", "field"),
    [
        ("x1", None, "x1"),  # None: left out
        ("distence", 3.0, "distence"),
        ("x0", "left", "x0"),
    ],
)
def test_a_wrong_area_in_the_mission_file_is_refused_with_its_path(
    key: str, value: Any, field: str
) -> None:
    load_mission("area_watch")  # every mission's behaviors registered
    data = tomllib.loads(MISSION_FILE.read_text())
    args = data["robot_types"]["R-2"]["behavior_sets"][4]["args"]
    if value is None:
        del args[key]
    else:
        args[key] = value
    with pytest.raises(ConfigError) as err:
        check_names(mission_from_data(data, str(MISSION_FILE)))
    assert err.value.field.replace('"', "") == f"robot_types.R-2.behavior_sets[4].args.{field}"
