"""The patrol mission (the ROS paper, section V).

Unit tests of the robots' beliefs and of the behavior sets from hand-made contexts, then
a team in one process on the real physics. The three experiments run as scenarios (real
fleets) in tests/test_chaos.py.
"""

from __future__ import annotations

import math
import tomllib
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from alliance_net.errors import ConfigError
from alliance_net.messages import Pose, SensorFrame
from alliance_net.mission import Mission, mission_from_data
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES
from missions.patrol.behaviors import (
    BACK_OFF,
    GOSSIP,
    WEDGED_AFTER,
    BoundaryPatrol,
    BoundaryPatrolArgs,
    Patrol,
    PatrolArgs,
    Report,
    ReportArgs,
    WanderSide,
    WanderSideArgs,
    _distance_to_wall,
    _nearest_wall,
    side_rays,
)
from robot_agent.arguments import ArgsDeprecationWarning, RobotArgs, robot_args
from robot_agent.behavior import (
    BEHAVIORS,
    AvoidObstacles,
    Command,
    Context,
    Status,
    blackboard_for,
)
from robot_agent.mission import check_names, load_mission
from tests.inproc_team import InProcessTeam

MIDDLE = Pose(1.0, 2.0, 0.0)
ROOM = PatrolArgs(room_x0=0.0, room_y0=0.0, room_x1=6.0, room_y1=4.0)
MISSION_FILE = Path(__file__).parent.parent / "missions" / "patrol" / "mission.toml"
PATROLS = ("boundary-patrol", "wander-left-side", "wander-right-side")


def tick(
    board: Patrol,
    now: float,
    n: int,
    *,
    pose: Pose = MIDDLE,
    ir: dict[str, float] | None = None,
    events: list[Any] | None = None,
    sent: list[tuple[str, dict[str, Any]]] | None = None,
    zones: tuple[str, ...] = (),
) -> Context[Patrol]:
    frame = SensorFrame(robot="r0", seq=n, sim_time=now, pose=pose, zones=zones)
    out = sent if sent is not None else []
    c = Context(
        robot="r0",
        now=now,
        frame=frame,
        ir=ir or {},
        body=BUILTIN_BODY_TYPES["R-2"],
        board=board,
        args=ROOM,
        emit=lambda k, d: out.append((k, d)),
        heard=lambda _t, _w: [],
        tick=n,
        events=events or [],
    )
    if n == 1:
        board.start(c)
    board.update(c)
    return c


def test_a_task_is_known_done_from_a_teammates_message_and_then_not_applicable() -> None:
    b = Patrol()
    wl = WanderSide("wander-left-side", "wander-left-side", {"side": "left"})
    c = tick(b, 0.0, 1)
    assert wl.applicable(c)
    done = {"task": "wander-left-side", "tasks": "wander-left-side"}
    c = tick(b, 1.0, 2, events=[(0.9, "r1", "done", done)])
    assert not wl.applicable(c)
    assert b.done["wander-left-side"] == ("r1", 0.9)


def test_what_a_robot_knows_done_it_repeats_so_that_one_lost_message_is_not_the_end() -> None:
    b = Patrol()
    sent: list[tuple[str, dict[str, Any]]] = []
    tick(b, 0.0, 1, sent=sent)
    tick(b, GOSSIP + 1, 2, sent=sent)
    assert sent == []  # nothing known done: nothing to say
    c = tick(b, GOSSIP + 2, 3, sent=sent)
    b.finish(c, "boundary-patrol")
    assert sent[-1] == ("done", {"task": "boundary-patrol", "tasks": "boundary-patrol"})
    tick(b, GOSSIP + 3, 4, sent=sent)
    assert len(sent) == 1  # not again at once
    tick(b, 2 * GOSSIP + 2, 5, sent=sent)
    assert sent[-1] == ("done", {"task": "", "tasks": "boundary-patrol"})


def test_report_is_applicable_only_once_all_three_patrol_tasks_are_done() -> None:
    b = Patrol()
    rep = Report(
        "report", "report", {"after": "boundary-patrol,wander-left-side,wander-right-side"}
    )
    c = tick(b, 0.0, 1)
    for i, task in enumerate(("boundary-patrol", "wander-left-side", "wander-right-side")):
        assert not rep.applicable(c)
        c = tick(b, 1.0 + i, 2 + i, events=[(1.0 + i, "r1", "done", {"tasks": task})])
    assert rep.applicable(c)
    c = tick(b, 9.0, 9, events=[(9.0, "r2", "report", {})])
    assert not rep.applicable(c)  # a teammate reported


def test_the_report_is_published_at_the_report_area() -> None:
    b = Patrol()
    rep = Report("report", "report", {"after": "x", "report_x": 3.0, "report_y": 3.4})
    sent: list[tuple[str, dict[str, Any]]] = []
    c = tick(b, 0.0, 1, pose=Pose(3.0, 1.0, math.pi / 2), sent=sent)
    rep.activate(c)
    assert rep.step(c).status is Status.RUNNING and sent == []
    c = tick(b, 1.0, 2, pose=Pose(3.05, 3.3, math.pi / 2), sent=sent)
    assert rep.step(c).status is Status.DONE
    assert [k for k, _d in sent] == ["report"] and b.reported
    # anywhere in the report area will do (a teammate may stand at its middle)
    b2, sent2 = Patrol(), []
    c = tick(b2, 0.0, 1, pose=Pose(2.7, 3.2, math.pi / 2), sent=sent2, zones=("report-area",))
    rep.activate(c)
    assert rep.step(c).status is Status.DONE and [k for k, _d in sent2] == ["report"]


def test_the_nearest_wall_and_the_distance_to_it() -> None:
    room = (0.0, 0.0, 6.0, 4.0)
    assert _nearest_wall(2.4, 0.8, room) == -math.pi / 2  # the front wall
    assert _nearest_wall(0.5, 2.0, room) == math.pi
    assert _nearest_wall(5.8, 2.0, room) == 0.0
    assert _nearest_wall(3.0, 3.5, room) == math.pi / 2
    assert _distance_to_wall(2.4, 0.8, -math.pi / 2, room) == 0.8
    assert _distance_to_wall(2.4, 0.8, 0.0, room) == 6.0 - 2.4


def test_side_rays_are_found_by_angle_frontmost_first() -> None:
    b = Patrol()
    c = tick(b, 0.0, 1, ir={"side:left:front": 0.2, "side:left:rear": 0.3, "side:right:front": 0.1})
    assert side_rays(c, "left") == (0.2, 0.3)
    assert side_rays(c, "right") == (0.1, math.inf)


def test_a_wanderer_counts_only_its_driving_on_its_own_side() -> None:
    b = Patrol()
    wl = WanderSide("wander-left-side", "wander-left-side", {"side": "left", "distance": 1.0})
    c = tick(b, 0.0, 1, pose=Pose(3.5, 2.0, math.pi))  # on the right half
    wl.activate(c)
    # drives 0.8 m on the wrong side, then 0.75 m on its own
    for i, x in enumerate([3.4, 3.2, 3.0, 2.8, 2.7]):
        c = tick(b, 1.0 + i, 2 + i, pose=Pose(x, 2.0, math.pi))
        assert wl.step(c).status is Status.RUNNING
    assert wl.covered == 0.0  # nothing yet on its side (x < 3 - margin)
    for i, x in enumerate([2.45, 2.3, 2.15, 2.0, 1.85, 1.7]):
        c = tick(b, 10.0 + i, 20 + i, pose=Pose(x, 2.0, math.pi))
        wl.step(c)
    assert math.isclose(wl.covered, 0.75, abs_tol=1e-9)
    steps = [
        wl.step(tick(b, 20.0 + i, 30 + i, pose=Pose(1.7 - 0.15 * (i + 1), 2.0, math.pi)))
        for i in range(3)
    ]
    assert steps[-1].status is Status.DONE and "wander-left-side" in b.done


def test_a_wanderer_off_its_side_heads_back() -> None:
    b = Patrol()
    wl = WanderSide("wander-left-side", "wander-left-side", {"side": "left"})
    c = tick(b, 0.0, 1, pose=Pose(4.0, 2.0, 0.0))  # facing +x, deep in the right half
    wl.activate(c)
    cmd = wl.step(c).command
    assert cmd.left == -cmd.right != 0.0  # turning round, in place
    c = tick(b, 1.0, 2, pose=Pose(4.0, 2.0, math.pi))  # now facing its side (-x)
    cmd = wl.step(c).command
    assert cmd.left == cmd.right > 0.0  # straight back


def test_avoid_obstacles_keeps_turning_one_way_while_something_is_near() -> None:
    """A wanderer facing a corner squarely sees it near on both sides, and which side is
    nearer flips with the IRs' noise from tick to tick: the competence keeps the way it
    chose until both sides are clear (choosing afresh each tick, it turned left and right
    on alternate ticks and stood in the corner until ψ)."""
    b = Patrol()
    avoid = AvoidObstacles({})
    forward = Command(0.1, 0.1)
    ways = []
    for n in range(1, 11):
        near_left = 0.10 if n % 2 else 0.12  # the nearer side flips every tick
        ir = {"front:left": near_left, "front:right": 0.22 - near_left}
        c = tick(b, n * 0.1, n, ir=ir)
        ways.append(avoid.adjust(c, forward))
    assert ways == [Command(0.1, -0.1)] * 10  # clockwise, away from the first nearer side
    clear = avoid.adjust(tick(b, 1.1, 11), forward)
    assert clear == forward  # nothing near: the behavior's command
    # near again, on the right this time: the way is chosen afresh
    again = avoid.adjust(tick(b, 1.2, 12, ir={"front:right": 0.1, "front:left": 0.14}), forward)
    assert again == Command(-0.1, 0.1)


def test_avoid_obstacles_leaves_a_turn_in_place_and_a_reverse_alone() -> None:
    b = Patrol()
    avoid = AvoidObstacles({})
    c = tick(b, 0.1, 1, ir={"front:left": 0.05, "front:right": 0.06})
    for cmd in (Command(-0.12, 0.12), Command(-0.25, 0.02), Command(-0.1, -0.1)):
        assert avoid.adjust(c, cmd) == cmd  # the behavior backing off or turning: as it is
    assert avoid.adjust(c, Command(0.1, 0.1)) == Command(0.1, -0.1)


def test_boundary_patrol_is_done_only_after_a_loop_round_the_room() -> None:
    b = Patrol()
    bp = BoundaryPatrol("boundary-patrol", "boundary-patrol", {})
    c = tick(b, 0.0, 1, pose=Pose(2.4, 0.8, -math.pi / 2))
    bp.activate(c)
    bp.phase, bp.found = "follow", (2.4, 0.3)
    wall = {"side:left:front": 0.15, "side:left:rear": 0.15}
    n = 2
    # a small loop (round a pillar, 2 m) back at the point, as far as a room's perimeter
    # by the count: not the room
    bp.travelled = 17.0
    for k in range(41):
        a = -2 * math.pi * k / 40
        x, y = 2.4 + 0.32 * math.sin(a), 0.3 + 0.32 * (1 - math.cos(a))
        c = tick(b, 1.0 + k, n, pose=Pose(x, y, math.pi + a), ir=wall)
        n += 1
        assert bp.step(c).status is Status.RUNNING
    # the room's perimeter (17 m) later, near every wall on the way, back at the point
    bp.travelled = 17.0
    bp.extent.see(0.3, 0.3)
    bp.extent.see(5.7, 3.7)
    c = tick(b, 60.0, n, pose=Pose(2.45, 0.3, math.pi - 0.1), ir=wall)
    assert bp.step(c).status is Status.DONE and "boundary-patrol" in b.done


def test_a_wall_follower_wedged_where_it_turns_backs_off_and_turns_again() -> None:
    """Following the wall on its left with a teammate parked ahead on its right, the
    follower turns right, away from what is ahead, and its corner meets the teammate: the
    turn gets nowhere (r0 stood so for 50 s at seed 628 of patrol_nofault). After
    WEDGED_AFTER s of turning without its heading changing it backs off, straight, for
    BACK_OFF s, then turns again; a turn that gets somewhere is left alone."""
    b = Patrol()
    bp = BoundaryPatrol("boundary-patrol", "boundary-patrol", {})
    west = Pose(5.3, 0.28, math.pi)
    c = tick(b, 0.0, 1, pose=west)
    bp.activate(c)
    bp.phase, bp.found = "follow", (5.7, 0.3)
    ahead = {"front:right": 0.1, "side:left:front": 0.15, "side:left:rear": 0.15}
    cmds = []
    for n in range(2, 2 + int((WEDGED_AFTER + BACK_OFF + 0.5) / 0.1)):
        cmds.append(bp.step(tick(b, n * 0.1, n, pose=west, ir=ahead)).command)
    turning = [k for k, c in enumerate(cmds) if c.left > 0 > c.right]
    backing = [k for k, c in enumerate(cmds) if c.left < 0 and c.right < 0]
    assert turning[0] == 0 and backing, cmds  # turns right first, then backs off
    assert (backing[0] + 2) * 0.1 > WEDGED_AFTER  # only once the turn got nowhere
    assert len(backing) == pytest.approx(BACK_OFF / 0.1, abs=1.5)
    assert turning[-1] > backing[-1]  # and then turns again
    # a turn that gets somewhere: no backing off
    bp.activate(c)
    bp.phase, bp.found = "follow", (5.7, 0.3)
    for n in range(100, 100 + int((WEDGED_AFTER + 1.0) / 0.1)):
        h = math.pi - 0.1 * (n - 100)
        cmd = bp.step(tick(b, n * 0.1, n, pose=Pose(5.3, 0.28, h), ir=ahead)).command
        assert not (cmd.left < 0 and cmd.right < 0)


def patrol_mission(edit: Callable[[dict[str, Any]], None] | None = None) -> Mission:
    """The shipped mission file, changed by ``edit`` (its TOML as a dict), checked as
    ``load_mission`` checks it."""
    load_mission("patrol")  # every mission's behaviors registered
    data = tomllib.loads(MISSION_FILE.read_text())
    if edit is not None:
        edit(data)
    return check_names(mission_from_data(data, str(MISSION_FILE)))


def decoded(m: Mission, robot: str = "r0") -> RobotArgs:
    classes = {s.name: BEHAVIORS[s.behavior] for s in m.sets_of(robot)}
    return robot_args(m, robot, classes, blackboard_for(classes))


def sets_of(data: dict[str, Any]) -> list[dict[str, Any]]:
    sets: list[dict[str, Any]] = data["robot_types"]["R-2"]["behavior_sets"]
    return sets


def test_the_mission_file_decodes_into_the_sets_and_the_blackboards_structs() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", ArgsDeprecationWarning)
        m = patrol_mission()
        a = decoded(m)
    assert a.board == PatrolArgs()  # the room of the file is the code's default room
    assert a.sets["boundary-patrol"] == BoundaryPatrolArgs(speed=0.2, gap=0.15)
    assert a.sets["wander-left-side"] == WanderSideArgs(side="left", distance=12.0)
    assert a.sets["wander-right-side"] == WanderSideArgs(side="right", distance=12.0)
    report = a.sets["report"]
    assert isinstance(report, ReportArgs) and report.tasks == PATROLS
    made = {s.name: BEHAVIORS[s.behavior](s.name, s.task, a.sets[s.name]) for s in m.sets_of("r0")}
    assert isinstance(made["report"], Report) and made["report"].after == PATROLS
    assert isinstance(made["wander-right-side"], WanderSide)
    assert made["wander-right-side"].side == "right"


def test_after_may_be_a_list_of_task_names_or_one_string_of_them() -> None:
    def as_list(data: dict[str, Any]) -> None:
        sets_of(data)[3]["args"]["after"] = list(PATROLS)

    report = decoded(patrol_mission(as_list)).sets["report"]
    assert report.after == PATROLS and report.tasks == PATROLS
    assert Report("report", "report", report).after == PATROLS
    assert Report("report", "report", {"after": list(PATROLS)}).after == PATROLS
    assert Report("report", "report", {"after": ",".join(PATROLS)}).after == PATROLS
    assert Report("report", "report", {}).after == ()


def test_a_set_made_from_a_dict_gets_the_defaults_the_structs_have() -> None:
    wl = WanderSide("wander-left-side", "wander-left-side", {})
    assert (wl.side, wl.distance, wl.margin, wl.speed) == ("left", 12.0, 0.35, 0.2)
    assert wl.args == WanderSideArgs()
    bp = BoundaryPatrol("boundary-patrol", "boundary-patrol", {"speed": "0.3"})
    assert (bp.gap, bp.speed) == (0.15, 0.3)  # a number as a string, as float() took it
    rep = Report("report", "report", {"robot": "r0"})  # a key no field takes: ignored
    assert (rep.target, rep.zone, rep.speed) == ((3.0, 3.4), "report-area", 0.2)
    with pytest.raises(ValueError, match="wander-up"):
        WanderSide("wander-up", "wander-up", {"side": "up"})


@pytest.mark.parametrize(
    ("where", "key", "value", "field"),
    [
        (1, "distnce", 3.0, "robot_types.R-2.behavior_sets[1].args.distnce"),
        (1, "side", "up", "robot_types.R-2.behavior_sets[1].args.side"),
        (3, "after", 3, "robot_types.R-2.behavior_sets[3].args.after"),
        (None, "room_x2", 6.0, "robot_types.R-2.defaults.args.room_x2"),
    ],
)
def test_a_wrong_argument_in_the_mission_file_is_refused_with_its_path(
    where: int | None, key: str, value: Any, field: str
) -> None:
    def edit(data: dict[str, Any]) -> None:
        if where is None:
            data["robot_types"]["R-2"]["defaults"]["args"][key] = value
        else:
            sets_of(data)[where]["args"][key] = value

    with pytest.raises(ConfigError) as err:
        patrol_mission(edit)
    assert err.value.field.replace('"', "") == field


def test_the_room_comes_from_the_robots_arguments() -> None:
    def bigger(data: dict[str, Any]) -> None:
        data["robot_args"] = {"r1": {"room_x1": 8.0}}

    m = patrol_mission(bigger)
    assert decoded(m, "r1").board == PatrolArgs(room_x1=8.0)
    assert decoded(m, "r0").board == PatrolArgs()
    b = Patrol()
    frame = SensorFrame(robot="r1", seq=1, sim_time=0.0, pose=MIDDLE)
    c = Context(
        robot="r1",
        now=0.0,
        frame=frame,
        ir={},
        body=BUILTIN_BODY_TYPES["R-2"],
        board=b,
        args=decoded(m, "r1").board,
        emit=lambda _k, _d: None,
        heard=lambda _t, _w: [],
    )
    b.start(c)
    assert b.room == (0.0, 0.0, 8.0, 4.0) and b.midline == 4.0


def test_a_team_in_one_process_patrols_and_reports() -> None:
    team = InProcessTeam("patrol", seed=2)
    run = team.run(400.0)
    assert run.complete_at is not None, "no report was published in the report area"
    done_by = {}
    for robot, traces in run.traces.items():
        for t in traces:
            if t.deactivated in ("boundary-patrol", "wander-left-side", "wander-right-side") and (
                t.end_reason is not None and t.end_reason.value == "done"
            ):
                done_by.setdefault(t.deactivated, robot)
    assert len(done_by) == 3 and len(set(done_by.values())) == 3, done_by
