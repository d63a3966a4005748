"""The box pushing behavior sets' sensory feedback, tick by tick, from hand-made contexts.

Each context is made as the agent makes it, by the authors' harness
(:func:`robot_agent.testing.context`): the mission's blackboard (:class:`Beliefs`) starts
on the first tick and updates once a tick, before any feedback is asked. No process, no
bus.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import pytest

import missions.box_pushing
from alliance_net.errors import ConfigError
from alliance_net.messages import Pose
from missions.box_pushing.behaviors import (
    Beliefs,
    BeliefsArgs,
    GenghisPush,
    GoHome,
    GoHomeArgs,
    PushArgs,
    R2Push,
    R2PushArgs,
)
from robot_agent.arguments import RobotArgs, robot_args
from robot_agent.behavior import BEHAVIORS, Context, Status, blackboard_for
from robot_agent.mission import Mission, load_mission
from robot_agent.testing import context


def tick(
    board: Beliefs,
    now: float,
    tick: int,
    *,
    args: BeliefsArgs,
    pose: Pose,
    ir: dict[str, float] | None = None,
    events: list[Any] | None = None,
    body: str = "R-2",
    bump: tuple[bool, ...] = (),
) -> Context[Beliefs]:
    """The context of one tick, made by the authors' harness (robot_agent.testing)."""
    return context(
        board,
        now=now,
        tick=tick,
        args=args,
        pose=pose,
        ir=ir,
        events=events or (),
        body=body,
        bump=bump,
    )


def genghis(
    board: Beliefs, now: float, n: int, events: list[Any] | None = None
) -> Context[Beliefs]:
    return tick(
        board,
        now,
        n,
        args=BeliefsArgs(end="right"),
        pose=Pose(1.6, 2.0, 0.0),
        ir={"whisker:left": 0.02, "whisker:right": 0.02},
        events=events,
        body="Genghis-II",
        bump=(True, False, False, False),
    )


def test_r2_sets_follow_the_last_pushed_end() -> None:
    board = Beliefs()
    left = R2Push("push-left", "push-left", R2PushArgs(end="left"))
    right = R2Push("push-right", "push-right", R2PushArgs(end="right"))
    args, pose = BeliefsArgs(end="left"), Pose(1.6, 3.0, 0.0)
    c = tick(board, 0.0, 1, args=args, pose=pose)
    assert (left.applicable(c), right.applicable(c)) == (True, False)  # "right was just pushed"
    c = tick(
        board, 1.0, 2, events=[(1.0, "r2-right", "pushed", {"end": "left"})], args=args, pose=pose
    )
    assert (left.applicable(c), right.applicable(c)) == (False, True)
    # a late copy of an older push changes nothing
    c = tick(
        board, 1.1, 3, events=[(0.5, "r2-right", "pushed", {"end": "right"})], args=args, pose=pose
    )
    assert (left.applicable(c), right.applicable(c)) == (False, True)


def test_feedback_does_not_change_the_beliefs() -> None:
    """applicable() is the sensory feedback and nothing else: asking it twice, or not at
    all, leaves the blackboard as the update left it."""
    board = Beliefs()
    left = R2Push("push-left", "push-left", R2PushArgs(end="left"))
    c = tick(board, 0.0, 1, args=BeliefsArgs(end="left"), pose=Pose(1.6, 3.0, 0.0))
    before = dict(vars(board))
    for _ in range(3):
        left.applicable(c)
    assert vars(board) == before


def test_genghis_pushes_while_a_teammate_pushes_the_other_end_and_goes_home_when_alone() -> None:
    board = Beliefs()
    push = GenghisPush("push", "push-right", PushArgs(end="right", push_time=4.0))
    home = GoHome("go-home", "go-home", GoHomeArgs(lonely_after=20.0))
    c = genghis(board, 0.0, 1)
    assert (push.applicable(c), home.applicable(c)) == (True, False)
    # Genghis-II pushes its end; at t = 10 a teammate pushes the left end: push again
    board.last_pushed = "right"
    c = genghis(board, 10.0, 2, events=[(10.0, "r2-left", "pushed", {"end": "left"})])
    assert (push.applicable(c), home.applicable(c)) == (True, False)
    # nobody pushes the other end for longer than lonely_after: go home
    board.last_pushed = "right"
    c = genghis(board, 31.0, 3)
    assert (push.applicable(c), home.applicable(c)) == (False, True)
    home.activate(c)
    step = home.step(genghis(board, 32.0, 4))
    assert step.status is Status.RUNNING
    assert step.command.left < 0  # backs away from the box


def test_a_push_says_done_when_it_ends_and_its_set_ends_in_that_tick() -> None:
    board = Beliefs()
    push = GenghisPush("push", "push-right", PushArgs(end="right", push_time=1.0))
    c = genghis(board, 0.0, 1)
    push.activate(c)
    statuses = [push.step(genghis(board, 0.1 * n, n)).status for n in range(2, 16)]
    assert Status.DONE in statuses
    first = statuses.index(Status.DONE)
    assert set(statuses[:first]) == {Status.RUNNING}
    assert 0.9 <= 0.1 * (first + 2) <= 1.3  # after push_time, give or take the jitter
    assert board.last_pushed == "right" and board.pushes == 1


def _at(board: Beliefs, now: float, x: float, y: float, n: int) -> Context[Beliefs]:
    return tick(board, now, n, args=BeliefsArgs(end="left", push_heading=0.0), pose=Pose(x, y, 0.0))


def test_the_here_and_far_sets_of_an_end_do_not_flicker_at_the_edge_of_its_spot() -> None:
    """A robot standing on the edge of its pushing spot, its position noisy: once it has
    been at the spot, the push-here set stays applicable and the push-far set does not (each
    flip would zero both motivations). Coming from outside it needs to be clearly in."""
    board = Beliefs()
    here = R2Push("push-left", "push-left", R2PushArgs(end="left", where="here", slack=0.22))
    far = R2Push("push-left-far", "push-left", R2PushArgs(end="left", where="far", slack=0.22))
    # the start: at the left end's spot, the right end "just pushed", so left is needed
    c = _at(board, 0.0, 2.3, 3.0, 1)
    assert (here.applicable(c), far.applicable(c)) == (True, False)
    answers = set()
    for n in range(2, 40):  # 0.20 to 0.24 m to the side of the spot: over the edge
        side = 0.22 + (0.02 if n % 2 else -0.02)
        c = _at(board, n * 0.1, 2.3, 3.0 - side, n)
        answers.add((here.applicable(c), far.applicable(c)))
    assert answers == {(True, False)}
    # clearly away: far; back to the edge (just outside): still far
    c = _at(board, 5.0, 2.3, 3.0 - 0.5, 50)
    assert (here.applicable(c), far.applicable(c)) == (False, True)
    c = _at(board, 5.1, 2.3, 3.0 - 0.24, 51)
    assert (here.applicable(c), far.applicable(c)) == (False, True)
    # clearly in: here, once it has been in for a second (settle) running
    seen = []
    for n in range(52, 70):
        c = _at(board, n * 0.1, 2.3, 3.0 - 0.1, n)
        seen.append((round(n * 0.1, 1), here.applicable(c), far.applicable(c)))
    assert {(h, f) for t, h, f in seen if t < 6.2} == {(False, True)}, seen
    assert {(h, f) for t, h, f in seen if t >= 6.2} == {(True, False)}, seen


def test_a_robot_idle_at_the_edge_of_its_spot_stays_there_through_its_positioning_noise() -> None:
    """An R-2 that stopped 0.93 m behind its end's spot, where the spot ends at 0.9 m, its
    positioning system noisy as the world's (0.03 m a coordinate): the here set stays
    applicable tick after tick. (Without the settling time it flipped to the far set 736
    ticks of these 3000; in box_readd at seed 201 each such flip zeroed the motivation
    that was to bring it to push there, and it pushed that end 18 s late, again and again.)"""
    import random

    board = Beliefs()
    args = R2PushArgs(end="left", where="here")
    here = R2Push("push-left", "push-left", args)
    far = R2Push("push-left-far", "push-left", msgspec.structs.replace(args, where="far"))
    c = _at(board, 0.0, 2.3, 3.0, 1)  # the start: at the spot
    assert (here.applicable(c), far.applicable(c)) == (True, False)
    rng = random.Random(7)
    answers = []
    for n in range(2, 3000):  # 300 s
        x, y = 2.3 - 0.93 + rng.gauss(0, 0.03), 3.0 + rng.gauss(0, 0.03)
        c = _at(board, n * 0.1, x, y, n)
        answers.append((here.applicable(c), far.applicable(c)))
    assert set(answers) == {(True, False)}, answers.count((False, True))
    # and one whose mean lies 0.3 m to the side of the spot (0.22 m wide each way), come
    # from elsewhere: far, however often the noise puts it inside for a tick
    board = Beliefs()
    here = R2Push("push-left", "push-left", args)
    far = R2Push("push-left-far", "push-left", msgspec.structs.replace(args, where="far"))
    c = _at(board, 0.0, 2.3, 3.0, 1)  # the start fixes the spot
    c = _at(board, 0.1, 2.3, 3.0 - 1.0, 2)  # then it is elsewhere
    assert (here.applicable(c), far.applicable(c)) == (False, True)
    answers = []
    for n in range(3, 3000):
        x, y = 2.3 + rng.gauss(0, 0.03), 3.0 - 0.3 + rng.gauss(0, 0.03)
        c = _at(board, n * 0.1, x, y, n)
        answers.append((here.applicable(c), far.applicable(c)))
    assert set(answers) == {(False, True)}, answers.count((True, False))


FINGERS = {"finger:left": 0.01, "finger:right": 0.01}


def test_a_robot_restarted_at_the_other_end_learns_which_end_it_is_at_from_a_teammate() -> None:
    """r2-left, started again mid-mission against the box's right end, claims no end until a
    teammate's push tells it which one it stands at: the end nearer the report, or the
    other one."""
    board = Beliefs()
    left_far = R2Push("push-left-far", "push-left", R2PushArgs(end="left", where="far"))
    args = BeliefsArgs(end="left", push_heading=0.0)
    at_right_end = Pose(2.0, 2.05, 0.0)
    c = tick(board, 30.0, 1, args=args, pose=at_right_end, ir=FINGERS)
    assert board.touch is not None and board.start_pose is None and board.at is None
    assert not left_far.applicable(c)  # knows no end yet: it waits to hear of one
    # the teammate pushed the left end, 0.9 m to its left: so this is the right end
    report = (30.5, "r2-right", "pushed", {"end": "left", "x": 2.02, "y": 2.95})
    c = tick(board, 30.5, 2, args=args, pose=at_right_end, ir=FINGERS, events=[report])
    assert board.start_pose is not None and board.start_pose[0] == "right"
    assert set(board.ends) == {"left", "right"}
    assert board.ends["right"] == (2.0, 2.05)


def standing_at(end: str, pose: Pose) -> tuple[Beliefs, Callable[[float, str, float, float], None]]:
    """A robot's beliefs after its first tick at the start, facing into ``end``; and a
    function that makes it hear a teammate's push of an end at a time."""
    board = Beliefs()
    args = BeliefsArgs(end=end, push_heading=0.0)
    tick(board, 0.0, 1, args=args, pose=pose)
    ticks = itertools.count(2)

    def hear(t: float, pushed: str, x: float, y: float) -> None:
        event = (t, "mate", "pushed", {"end": pushed, "x": x, "y": y})
        tick(board, t, next(ticks), args=args, pose=pose, events=[event])

    return board, hear


def test_a_report_of_an_end_where_the_box_cannot_be_is_ignored() -> None:
    board, hear = standing_at("left", Pose(1.6, 2.95, 0.0))
    assert board.ends == {"left": (1.6, 2.95)}
    hear(3.0, "right", 7.7, 2.05)
    assert "right" not in board.ends  # 6 m ahead of the left end: a wall, not the box
    hear(4.0, "right", 1.7, 2.05)
    assert board.ends["right"] == (1.7, 2.05)


def test_an_end_far_ahead_of_an_old_report_of_the_other_end_is_believed() -> None:
    """A robot held for 90 s knew both ends where they were before; meanwhile its teammate
    pushed the box 0.9 m on. The teammate's report of the left end is far ahead of the right
    end the robot knew, which it must not take for a contradiction: the right end can only
    have gone forward too (box_readd at seed 503: each old end vetoed news of the other, and
    the robot pushed air 1 m behind the box to the end). An end far behind the other stays
    implausible, however old the other is."""
    board, hear = standing_at("right", Pose(2.40, 2.02, 0.0))
    assert board.ends == {"right": (2.40, 2.02)}
    hear(2.0, "left", 3.4, 2.96)
    assert "left" not in board.ends  # 1 m ahead of a right end known 2 s ago: not the box
    hear(130.0, "left", 1.3, 2.96)
    assert "left" not in board.ends  # 1.1 m behind it: not the box, however old
    hear(130.6, "left", 3.29, 2.96)
    assert board.ends["left"] == (3.29, 2.96)  # ahead of one 130 s old: the box has gone on


def test_a_push_against_something_that_does_not_give_tells_no_position() -> None:
    """Pushing a wall: the robot's fingers touch, it does not move; the pushed event says
    which end it pushed but not where, and the robot forgets that place."""
    sent: list[dict[str, Any]] = []
    board = Beliefs()
    push = R2Push("push-left", "push-left", R2PushArgs(end="left", push_jitter=0.0))
    args = BeliefsArgs(end="left", push_heading=0.0)
    wall = Pose(7.7, 2.95, 0.0)
    c = tick(board, 0.0, 1, args=args, pose=wall, ir=FINGERS)
    c.emit = lambda kind, data: sent.append(data)
    assert push.applicable(c)
    push.activate(c)
    n, now = 1, 0.0
    while not sent and n < 100:
        n, now = n + 1, now + 0.1
        c = tick(board, now, n, args=args, pose=wall, ir=FINGERS)
        c.emit = lambda kind, data: sent.append(data)
        push.step(c)
    assert sent == [{"end": "left"}]
    assert "left" not in board.ends


def _decoded(mission: Mission, robot: str) -> RobotArgs:
    classes = {s.name: BEHAVIORS[s.behavior] for s in mission.sets_of(robot)}
    return robot_args(mission, robot, classes, blackboard_for(classes))


def test_the_shipped_mission_decodes_into_the_behaviors_args() -> None:
    """Each set's arguments: the type's defaults, under the robot's, under the set's own
    (an R-2's ``end`` in robot_args is where it starts; a set's own is the end it pushes)."""
    mission = load_mission("box_pushing")
    left = _decoded(mission, "r2-left")
    assert left.board == BeliefsArgs(end="left", box_length=1.2, push_heading=0.0)
    far = left.sets["push-right-far"]
    assert far == R2PushArgs(end="right", where="far", push_time=2.0, push_speed=0.125)
    assert isinstance(far.push_time, float)  # an int in the file would be a float too
    assert R2Push("push-right-far", "push-right", far).lane == 0.7
    assert R2Push("push-left", "push-left", left.sets["push-left"]).lane == 0.4
    assert R2Push("x", "push-left", R2PushArgs(end="left", lane=0.55)).lane == 0.55
    genghis = _decoded(mission, "genghis")
    assert genghis.board == BeliefsArgs(end="right", push_heading=0.0)
    assert genghis.sets["push"] == PushArgs(end="right", push_time=5.0, push_speed=0.04, min_give=0)
    assert genghis.sets["go-home"] == GoHomeArgs(lonely_after=20.0, speed=0.05)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("box_length = 1.2 }", "box_lenght = 1.2 }", 'robot_types."R-2".defaults.args.box_lenght'),
        ('where = "far" }', 'where = "farther" }', 'robot_types."R-2".behavior_sets[2].args.where'),
        ("push_time = 5.0,", 'push_time = "5",', 'robot_types."Genghis-II".behavior_sets[0].args'),
        ('end = "right"\npush_heading', 'end = "right"\npush_headin', "robot_args.r2-right"),
    ],
)
def test_a_wrong_argument_in_the_mission_file_is_refused_with_its_field(
    tmp_path: Path, old: str, new: str, field: str
) -> None:
    text = (Path(missions.box_pushing.__file__).parent / "mission.toml").read_text()
    assert old in text
    path = tmp_path / "mission.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_mission(str(path))
    assert field in str(err.value)


def test_a_pusher_squares_up_by_turning_toward_the_nearer_side_of_the_face() -> None:
    """The finger IRs look straight ahead from the front corners. The face of a turned box
    further off on the left than on the right is squared up to by turning clockwise (the
    left finger then comes closer to it); turning the other way took the pusher off the
    face's normal, to its 17-degree limit, and it slid along a turned box."""
    board = Beliefs()
    push = R2Push("push-left", "push-left", R2PushArgs(end="left"))
    args, pose = BeliefsArgs(end="left"), Pose(1.6, 3.0, 0.0)
    fingers = {"finger:left": 0.12, "finger:right": 0.04}
    c = tick(board, 0.0, 1, args=args, pose=pose, ir=fingers)
    turn = push._square(c, c.drive(0.1))
    assert turn.right < turn.left  # clockwise: the right wheel slower
    mirrored = {"finger:left": 0.04, "finger:right": 0.12}
    c = tick(board, 0.1, 2, args=args, pose=pose, ir=mirrored)
    turn = push._square(c, c.drive(0.1))
    assert turn.left < turn.right  # counter-clockwise
    # at the limit (already 0.35 rad clockwise of the push line) it turns no further
    c = tick(board, 0.2, 3, args=args, pose=Pose(1.6, 3.0, -0.35), ir=fingers)
    turn = push._square(c, c.drive(0.1))
    assert turn.left == pytest.approx(turn.right)


def test_a_robot_that_just_pushed_an_end_leaves_the_crossing_to_a_teammate_there_too() -> None:
    """Both R-2s at the left end (r2-left stopped on its way there): r2-right pushes the
    left end; for ``give_way`` seconds it does not set off for the right end, since
    r2-left claimed the left end lately and is as near to the right one; alone (nobody
    heard claiming the left end), it sets off at once."""
    board = Beliefs()
    far_right = R2Push("push-right-far", "push-right", R2PushArgs(end="right", where="far"))
    args = BeliefsArgs(end="right")
    claims = {"push-left": ["r2-left"]}

    def heard(task: str, _within: float) -> list[str]:
        return claims.get(task, [])

    left_end = Pose(1.6, 3.0, 0.0)

    def at(now: float, n: int, pose: Pose = left_end) -> Context[Beliefs]:
        c = tick(board, now, n, args=args, pose=pose)  # (ticks apart: no settling)
        c.heard = heard
        return c

    at(0.0, 1, Pose(1.6, 2.1, 0.0))  # it started at the right end; it is at the left now
    board.last_pushed, board.last_pushed_at = "left", 10.0
    board.own_push = ("left", 10.0)
    board.learn("left", (1.6, 3.0), 10.0)
    board.learn("right", (1.6, 2.1), 5.0)
    assert not far_right.applicable(at(11.0, 5))  # gives way
    assert far_right.applicable(at(13.5, 9))  # give_way (3 s) is over
    claims.clear()
    board.own_push = ("left", 20.0)
    assert far_right.applicable(at(21.0, 20))  # nobody else claimed the left end
