"""The hazardous waste cleanup mission (Parker 1998, section IV) and L-ALLIANCE over trials.

Unit tests of the mission's beliefs and of its plan, a team in one process on the real
physics, and ``alliance trials`` on real fleets (its learning under a sensor fault
included). The four experiments run as scenarios in tests/test_chaos.py.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from alliance_net.core.learning import Learner, LearningParams
from alliance_net.core.params import BehaviorSetParams, RobotParams
from alliance_net.messages import MissionEvent, Pose, SensorFrame
from alliance_net.record import ActiveSpan
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES
from missions.hazardous_waste.behaviors import (
    LANE_TIME,
    PRESSED,
    REJECT_TIME,
    TRACK,
    Bounds,
    MoveSpill,
    Site,
    SiteArgs,
)
from missions.hazardous_waste.checks import best_plan, one_robot_per_spill, only_reporting
from robot_agent.behavior import Context
from tests.fleet_helpers import assert_no_fleet_process_left
from tests.inproc_team import InProcessTeam


def test_the_locations_come_from_the_extremes_of_the_positions() -> None:
    b = Bounds()
    for x, y in ((0.3, 0.3), (4.7, 0.3), (4.7, 3.7), (0.3, 3.7), (2.0, 1.0)):
        b.see(x, y)
    loc = b.locations()
    # the room is the extremes plus the clearance the robot keeps from the walls
    assert (loc["room_x0"], loc["room_y0"], loc["room_x1"], loc["room_y1"]) == pytest.approx(
        (0.0, 0.0, 5.0, 4.0)
    )
    assert (loc["left_x"], loc["left_y"]) == pytest.approx((1.25, 1.0))  # left half, front
    assert (loc["right_x"], loc["right_y"]) == pytest.approx((3.75, 1.0))
    assert (loc["goal_x"], loc["goal_y"]) == pytest.approx((2.5, 4.0 - 0.19 * 4.0))  # back


def _known(site: Site) -> None:
    b = Bounds()
    b.see(0.3, 0.3)
    b.see(4.7, 3.7)
    site.learn_places(dict(b.locations()), "green")


def test_the_first_well_formed_report_of_the_locations_is_believed() -> None:
    s = Site()
    s.learn_places({"left_x": "nowhere"}, "rogue")
    assert not s.known()
    _known(s)
    assert s.known() and s.found_by == "green"
    s.learn_places({**{k: 0.0 for k in Bounds().locations()}}, "gold")
    assert s.found_by == "green" and s.places["goal"][1] > 3.0


def test_locations_under_which_both_spills_are_empty_from_the_start_are_forgotten() -> None:
    s = Site()
    _known(s)
    s.empty_at["left"] = 10.0
    s.check_places(11.0)
    assert s.known()  # one empty site says nothing
    s.empty_at["right"] = 12.0
    s.check_places(13.0)
    assert not s.known() and s.relocated == 1
    _known(s)
    s.delivered["left"] = 1  # once an object came from a site, the places were right
    s.empty_at.update(left=20.0, right=21.0)
    s.check_places(22.0)
    assert s.known()


def test_a_sweep_that_found_nothing_is_believed_for_a_while() -> None:
    s = Site()
    s.empty_at["left"] = 100.0
    assert s.empty("left", 100.0 + s.recheck - 1)
    assert not s.empty("left", 100.0 + s.recheck + 1)  # then a robot looks again
    assert not s.empty("right", 100.0)


def _sees(
    board: Site,
    now: float,
    n: int,
    ir: dict[str, float],
    bump: bool = False,
    at: tuple[float, float] = (3.2, 1.0),
) -> Context[Site]:
    """Tick ``n`` of an R-2 standing at ``at``, facing +x (by default, toward the right
    spill)."""
    frame = SensorFrame(
        robot="blue",
        seq=n,
        sim_time=now,
        pose=Pose(at[0], at[1], 0.0),
        bump=(bump, False, False, False),
    )
    c = Context(
        robot="blue",
        now=now,
        frame=frame,
        ir=ir,
        body=BUILTIN_BODY_TYPES["R-2"],
        board=board,
        args=SiteArgs(),
        emit=lambda _k, _d: None,
        heard=lambda _t, _w: [],
        tick=n,
    )
    if n == 1:
        board.start(c)
        _known(board)
    board.update(c)
    return c


def _approaching(ir: dict[str, float]) -> tuple[Site, MoveSpill]:
    board = Site()
    move = MoveSpill("move-spill-right", "move-spill-right", {"site": "right"})
    c = _sees(board, 0.1, 1, ir)
    move.activate(c)
    move.step(c)
    assert move.phase == "approach" and move.target is not None
    return board, move


def test_what_spans_the_front_without_breaking_the_beam_is_given_up() -> None:
    """A spill object centred on the gripper breaks the beam as it meets the robot's front;
    a teammate or a crate, seen by both sides' forward IRs, does not. Pushing one for
    PRESSED s ends the approach, and it is not approached again for REJECT_TIME s. An
    object met off-centre (one side sees it) or nothing at the bumper does not end it."""
    ahead = {"front:left": 0.2}
    wide = {"front:left": 0.02, "front:right": 0.02}
    one_side = {"front:left": 0.02}
    for case in ("wide", "one side", "not pressed"):
        board, move = _approaching(ahead)
        target = move.target
        for n in range(2, 2 + int((PRESSED + 0.5) / 0.1)):
            ir = {"wide": wide, "one side": one_side}.get(case, ahead)
            move.step(_sees(board, n * 0.1, n, ir, bump=case != "not pressed"))
        if case == "wide":
            assert move.phase == "sweep" and target is not None, case
            assert move.rejects(target, 5.0), case
            assert move.step(_sees(board, 5.0, 60, ahead)) is not None
            assert move.phase != "approach"  # the same sighting is not taken again
        else:
            assert move.phase == "approach" and not move.rejected, case


def test_an_object_in_front_of_the_fingers_is_not_given_up_as_beside_the_robot() -> None:
    """A target taken from afar can be off by more than TRACK (the robot's own pose is
    noisy), and the robot then comes within 0.2 m of where it thought the object was with
    the object in front of its fingers (waste_nofault at seed 520: given up 0.34 m from
    it, and the spill kept its last object for 80 s more). What the finger IRs see is
    the target; the approach goes on."""
    board, move = _approaching({"front:left": 0.2})
    assert move.target is not None
    near = (move.target[0] - 0.15, move.target[1] - 0.05)  # "beside" the old target
    fingers = {"finger:left": 0.05, "finger:right": 0.06}
    move.step(_sees(board, 0.2, 2, fingers, at=near))
    assert move.phase == "approach" and not move.rejected
    assert move.target is not None and move.target[0] > near[0] + 0.3  # ahead of the fingers
    board, move = _approaching({"front:left": 0.2})  # the same, the fingers seeing nothing
    move.step(_sees(board, 0.2, 2, {}, at=near))
    assert move.phase == "sweep" and move.rejected  # beside the target: given up


def test_a_point_given_up_on_is_tried_again_later_in_the_same_activation() -> None:
    """An object given up on (here: pushed askew until the approach ends) is not taken for
    REJECT_TIME s, then it is: the sweep is not over before it has had a second try (a
    spill once kept its last object through 80 s of sweeping beside it)."""
    ahead = {"front:left": 0.2}
    wide = {"front:left": 0.02, "front:right": 0.02}
    board, move = _approaching(ahead)
    n = 2
    while move.phase == "approach":
        move.step(_sees(board, n * 0.1, n, wide, bump=True))
        n += 1
    given_up = n * 0.1
    move.step(_sees(board, given_up + REJECT_TIME - 1.0, n, ahead))
    assert move.phase == "sweep"
    move.step(_sees(board, given_up + REJECT_TIME + 0.1, n + 1, ahead))
    assert move.phase == "approach" and move.target is not None


def test_an_approach_keeps_to_the_object_it_chose() -> None:
    """Sightings that jump between two points further apart than an object (the corners
    of a teammate, two objects side by side) do not drag the target to and fro."""
    left_only = {"front:left": 0.2}
    right_only = {"front:right": 0.2}
    board, move = _approaching(left_only)
    first = move.target
    assert first is not None
    for n in range(2, 12):
        move.step(_sees(board, n * 0.1, n, right_only if n % 2 else left_only))
        assert move.target is not None and math.dist(move.target, first) < TRACK


def test_an_object_seen_while_homing_on_another_is_gone_to_first_next_time() -> None:
    """A sighting far from the object being approached is another object: remembered, and
    the next activation on that site heads there before it sweeps; once there and nothing
    is seen, it is forgotten."""
    board, move = _approaching({"front:left": 0.2})
    other = {"front:right": 0.2}  # 0.25 m from the target: not it
    move.step(_sees(board, 0.2, 2, other))
    assert len(board.seen["right"]) == 1
    seen = board.seen["right"][0]
    again = MoveSpill("move-spill-right", "move-spill-right", {"site": "right"})
    c = _sees(board, 10.0, 3, {})
    again.activate(c)
    again.step(c)
    assert again.phase == "go" and again.recalled == [seen]  # not sweeping yet
    # arrived (within 0.3 m) and nothing in sight: the object has gone
    c = _sees(board, 10.1, 4, {}, at=(seen[0] - 0.2, seen[1]))
    again.step(c)
    assert not again.recalled and not board.seen["right"]


def test_a_sweep_goes_on_past_a_point_it_cannot_reach() -> None:
    """A lane point that a teammate stands on is given up after LANE_TIME s, and the
    sweep goes on with the next, instead of trying for it until the robot acquiesces."""
    board = Site()
    move = MoveSpill("move-spill-right", "move-spill-right", {"site": "right"})
    c = _sees(board, 0.1, 1, {})
    move.activate(c)
    move.step(c)
    assert move.phase == "sweep"
    first, n = move.lanes[0], 2
    while n * 0.1 < LANE_TIME - 0.5:  # held where it is (wedged against the teammate)
        move.step(_sees(board, n * 0.1, n, {}))
        n += 1
    assert move.lanes[0] == first
    for k in range(n, n + 15):
        move.step(_sees(board, k * 0.1, k, {}))
    assert move.phase == "sweep" and move.lanes and move.lanes[0] != first


def test_a_sweep_begins_on_the_side_the_robot_comes_from() -> None:
    """From the entrance the sweep begins with the site's front row; back from the goal it
    begins with the row beyond the site, where objects shoved by robots passing by end up,
    and it begins each time at the row's end nearer the robot."""
    board = Site()
    _known(board)
    cx, cy = board.places["right"]
    for at, first_row, first_end in (
        ((cx - 0.3, cy - 0.6), min, min),  # below: the front row first, from its left
        ((cx + 0.3, cy + 1.2), max, max),  # above: the row beyond first, from its right
    ):
        move = MoveSpill("move-spill-right", "move-spill-right", {"site": "right"})
        c = _sees(board, 0.1, 1, {}, at=at)
        move.activate(c)
        move.phase = "sweep"
        move.step(c)
        assert move.lanes
        rows = sorted({p[1] for p in move.lanes})
        assert len(rows) == 4 and move.lanes[0][1] == first_row(rows), (at, move.lanes)
        ends = sorted({p[0] for p in move.lanes})
        assert move.lanes[0][0] == first_end(ends), (at, move.lanes)
        assert move.lanes[2][1] != move.lanes[0][1] and move.lanes[2][0] == move.lanes[1][0]


def _params(**fields: object) -> RobotParams:
    def bs(name: str, task: str) -> BehaviorSetParams:
        return BehaviorSetParams(
            name=name, task=task, delta_fast=1.0, delta_slow=0.1, phi=150, psi=150, lambda_=300
        )

    return RobotParams(
        robot="blue",
        theta=10.0,
        rho=1.0,
        tau=5.0,
        tasks=["find", "move"],
        teammates=["gold", "green"],
        behavior_sets=[bs("methodical", "find"), bs("wander", "find"), bs("move", "move")],
        **fields,  # type: ignore[arg-type]
    )


def test_a_set_that_keeps_failing_is_learned_slow_for_its_robot_alone() -> None:
    """BLUE's wall following fails (its side IRs are dead): the failed attempts count
    ``failure_factor`` times their length, and only against that set, not its task."""
    lr = Learner(_params(), LearningParams(min_delay=1.0, max_delay=12.0, failure_factor=2.0))
    lr.own_attempt("methodical", 150.0, done=False)
    lr.record("gold", "find", 85.0)
    lr.record("blue", "move", 25.0)
    lr.own_attempt("move", 25.0, done=True)
    assert lr.set_time("methodical") == pytest.approx(300.0)
    assert lr.set_time("wander") is None
    rates = lr.rates()
    # the longest time known gets the longest delay: θ/δ_fast = max_delay
    assert 10.0 / rates["methodical"].delta_fast_cat2 == pytest.approx(12.0)  # type: ignore[operator]
    assert rates["wander"].delta_fast_cat2 is None  # unknown: the configured rate
    assert not rates["methodical"].best  # slower than GOLD, which was seen at it
    knowledge = lr.knowledge()
    assert knowledge.sets["methodical"] == [300.0]
    again = Learner(_params(), LearningParams(min_delay=1.0, max_delay=12.0), knowledge)
    assert again.set_time("methodical") == pytest.approx(300.0)


def test_no_robot_is_best_at_a_task_no_teammate_was_seen_at() -> None:
    lr = Learner(_params(), LearningParams())
    lr.own_attempt("methodical", 400.0, done=False)
    lr.record("gold", "move", 30.0)  # a teammate is known, but not at find
    assert not lr.rates()["methodical"].best


def test_the_floor_keeps_phi_and_psi_at_least_as_configured() -> None:
    lr = Learner(_params(), LearningParams(floor_at_configured=True))
    lr.record("gold", "find", 20.0)
    lr.own_attempt("methodical", 30.0, done=True)
    r = lr.rates()["methodical"]
    assert r.phi["gold"] == 150.0 and r.psi == 150.0
    assert r.delta_slow["gold"] == pytest.approx(0.1)
    lr2 = Learner(_params(), LearningParams(floor_at_configured=False))
    lr2.record("gold", "find", 20.0)
    lr2.own_attempt("methodical", 30.0, done=True)
    r2 = lr2.rates()["methodical"]
    assert r2.phi["gold"] == 20.0 and r2.psi == 30.0


def test_the_best_plan_is_the_smallest_largest_load() -> None:
    times = {
        ("a", "find-locations-methodical"): 80.0,
        ("b", "find-locations-methodical"): 90.0,
        ("a", "move-spill-left"): 20.0,
        ("b", "move-spill-left"): 30.0,
        ("b", "move-spill-right"): 25.0,
        ("c", "move-spill-right"): 20.0,
        ("c", "report-progress"): 4.0,
        ("a", "report-progress"): 10.0,
    }
    plan = best_plan(times, {"move-spill-left": 2, "move-spill-right": 2}, 90.0)
    assert plan is not None
    # a finds (80 s); a moves the left spill (2 x 20), c the right (2 x 20) and makes the
    # one report owed while moving (80 + 44 s crosses 90 s once): 80 + 44
    assert plan["time"] == pytest.approx(124.0)
    assert plan["finder"] == ["a", "find-locations-methodical"]
    assert plan["reporter"] == "c"
    assert sorted(plan["assignment"]["a"]) == ["move-spill-left", "move-spill-left"]
    # a spill is one sequence: with one robot fast at both, the spills still bound it
    one = {**times, ("a", "move-spill-right"): 1.0, ("a", "move-spill-left"): 1.0}
    plan1 = best_plan(one, {"move-spill-left": 2, "move-spill-right": 2}, 1000.0)
    assert plan1 is not None and plan1["time"] == pytest.approx(80.0 + 4.0)


def test_the_plan_that_keeps_the_specialist_reporting_gives_it_no_spill() -> None:
    times = {
        ("a", "find-locations-methodical"): 80.0,
        ("a", "move-spill-left"): 20.0,
        ("a", "move-spill-right"): 20.0,
        ("b", "move-spill-left"): 30.0,
        ("b", "move-spill-right"): 40.0,
        ("c", "move-spill-right"): 20.0,
        ("c", "move-spill-left"): 25.0,
        ("c", "report-progress"): 4.0,
        ("b", "report-progress"): 10.0,
    }
    objects = {"move-spill-left": 2, "move-spill-right": 2}
    free = best_plan(times, objects, 1000.0)
    assert free is not None and "c" in free["assignment"]
    kept = best_plan(only_reporting(times, "c"), objects, 1000.0)
    assert kept is not None and kept["reporter"] == "c"
    assert "c" not in kept["assignment"]  # it only reports
    # a and b share the spills: b's best is 2 x 30 on the left, a the right (2 x 20)
    assert kept["time"] == pytest.approx(80.0 + 60.0) and kept["time"] > free["time"]


def test_blue_alone_cannot_follow_the_walls_and_gives_up() -> None:
    """With its side IRs dead BLUE never closes the loop round the room: its wall following
    fails at its max_time; GREEN alone finds the locations that way."""
    team = InProcessTeam("hazardous_waste", seed=3)
    for other in ("green", "gold"):
        team.kill(other, remove_body=True)
    run = team.run(260.0, stop_on_complete=False)
    ends = [
        (t.now, t.deactivated, t.end_reason)
        for t in run.traces["blue"]
        if t.deactivated == "find-locations-methodical"
    ]
    assert ends and ends[0][2] is not None and ends[0][2].value == "failed", ends
    assert not team.agents["blue"].board.known()

    green = InProcessTeam("hazardous_waste", seed=3)
    for other in ("blue", "gold"):
        green.kill(other, remove_body=True)
    green.run(200.0, stop_on_complete=False)
    board = green.agents["green"].board
    assert board.known() and board.found_by == "green"
    assert math.dist(board.places["left"], (1.25, 1.1)) < 0.4
    assert math.dist(board.places["right"], (3.75, 1.1)) < 0.4
    assert math.dist(board.places["goal"], (2.5, 3.25)) < 0.4


@pytest.mark.parametrize("seed", [1, 2])
def test_a_team_without_knowledge_cleans_up_one_robot_a_spill(seed: int) -> None:
    team = InProcessTeam("hazardous_waste", seed=seed)
    run = team.run(900.0)
    assert run.complete_at is not None, "the spills were not all delivered"
    # one robot per spill at a time (beyond a simultaneous start that R4 settles)
    on: dict[str, list[tuple[float, float, str]]] = {}
    for robot, traces in run.traces.items():
        start: tuple[float, str] | None = None
        for t in traces:
            if start is not None and (t.deactivated or t.now == traces[-1].now):
                on.setdefault(start[1], []).append((start[0], t.now, robot))
                start = None
            if t.activated and t.active_task and t.active_task.startswith("move-spill"):
                start = (t.now, t.active_task)
    for task, spans in on.items():
        for a0, a1, ra in spans:
            for b0, b1, rb in spans:
                if ra != rb:
                    assert min(a1, b1) - max(a0, b0) <= 2.0, (task, ra, rb, a0, b0)


def _trials(*args: str) -> tuple[int, str]:
    out = subprocess.run(
        [sys.executable, "-m", "alliance_app", "trials", "hazardous_waste", *args],
        capture_output=True,
        text=True,
        timeout=1200,
        check=False,
    )
    return out.returncode, out.stdout + out.stderr


@pytest.mark.slow
def test_trials_learn_and_end_with_the_comparison(tmp_path: Path) -> None:
    out = tmp_path / "trials"
    code, text = _trials("--trials", "3", "--out", str(out))
    try:
        assert code == 0, text
        last = text.strip().splitlines()[-1]
        assert last.startswith("trial completion: first "), last
        r = json.loads((out / "trials.json").read_text())
        times = [t["time"] for t in r["trials"]]
        assert len(times) == 3 and all(t["completed"] for t in r["trials"]), times
        # trial 1 starts from nothing: BLUE, first by the tie-break, tries wall following
        # and gives it up; once that is learned the team is much faster at once, and no
        # later trial is as slow (one can still lose time on a move given up, as trial 3
        # does at this seed), and BLUE never follows walls again
        assert times[1] < 0.8 * times[0] and max(times[1:]) < times[0], times
        assert all(
            "find-locations-methodical" not in t["sets"].get("blue", {}) for t in r["trials"][1:]
        ), [t["sets"] for t in r["trials"]]
        assert r["optimum"] and r["optimum"]["time"] <= times[-1] * 1.05, r["optimum"]
        # every object of the world counts, the last one too (its delivery ends the run
        # before its event goes out)
        world = json.loads((out / "trial-01" / "world.json").read_text())
        spills = [o["name"] for o in world["objects"] if o["kind"] == "spill"]
        assert r["optimum"]["objects"] == {
            f"move-spill-{side}": sum(1 for n in spills if f"-{side}-" in n)
            for side in ("left", "right")
        }, r["optimum"]["objects"]
        kept = r["optimum"].get("reporter_only")
        if kept:  # the plan with the last trial's lone reporter only reporting
            assert kept["time"] >= r["optimum"]["time"] - 1e-6
            assert kept["reporter"] not in kept["assignment"], kept
        assert ("only reporting, as in the last trial" in text) == bool(kept)
        assert f"first {times[0]:.1f} s, last {times[-1]:.1f} s" in last
        assert (out / "learning.png").stat().st_size > 10_000
        assert "learning.png" in (out / "trials.html").read_text()
        for k in ("green", "blue", "gold"):
            knowledge = json.loads((out / "knowledge" / f"hazardous_waste-{k}.json").read_text())
            assert knowledge["robot"] == k and knowledge["trials"]
        assert "trial 1: complete" in text and "find-locations" in text
        code2, text2 = _trials("--trials", "1", "--out", str(out))
        assert code2 == 2 and "already holds trials" in text2, text2
    finally:
        for d in sorted(out.glob("trial-*")):
            assert_no_fleet_process_left(d)


@pytest.mark.slow
def test_a_robot_that_degrades_is_learned_slow_at_what_needs_the_sensor(tmp_path: Path) -> None:
    """From the shipped knowledge GREEN finds the locations by following the walls; from
    trial 2 on its side IRs are dead, its wall following fails, and in trial 3 the
    locations are found without wall following by GREEN (by its wandering, which needs no
    side IRs, or by a teammate)."""
    out = tmp_path / "degrade"
    code, text = _trials(
        "--trials", "3", "--from-shipped", "--degrade", "green:ir:side@2", "--out", str(out)
    )
    try:
        assert code in (0, 1), text
        r = json.loads((out / "trials.json").read_text())
        sets = [t["sets"] for t in r["trials"]]
        assert sets[0]["green"].get("find-locations-methodical", 0) > 50, sets[0]
        assert r["trials"][1]["degraded"] == "green:ir:side"
        green = json.loads((out / "knowledge" / "hazardous_waste-green.json").read_text())
        assert max(green["sets"]["find-locations-methodical"]) > 200, green["sets"]
        third = sets[2]
        assert third["green"].get("find-locations-methodical", 0) < 2.0, third
        finders = {
            robot
            for robot, per_set in third.items()
            if per_set.get("find-locations-methodical", 0) + per_set.get("find-locations-wander", 0)
            > 50
        }
        assert finders, third
        assert r["trials"][2]["completed"], r["trials"][2]
    finally:
        for d in sorted(out.glob("trial-*")):
            assert_no_fleet_process_left(d)


def test_two_robots_on_one_spill_is_a_clash_unless_one_took_over_after_phi() -> None:
    def run(spans: list[ActiveSpan], delivered: list[float]) -> Any:
        events = [
            MissionEvent(robot="a", kind="delivered", sim_time=t, data={"site": "right"})
            for t in delivered
        ]
        record = SimpleNamespace(events=lambda kind: events if kind == "delivered" else [])
        return SimpleNamespace(spans=spans, record=record)

    left = ActiveSpan("c", "move-spill-left", "move-spill-left", 0.0, 500.0, "done")
    # b starts 40 s into a's object: a clash
    a = ActiveSpan("a", "move-spill-right", "move-spill-right", 100.0, 200.0, "done")
    b = ActiveSpan("b", "move-spill-right", "move-spill-right", 140.0, 180.0, "done")
    ok, ev = one_robot_per_spill(run([left, a, b], []))  # type: ignore[arg-type]
    assert not ok and ev["clashes"]["move-spill-right"][0][:2] == ("a", "b")
    # b starts 95 s into a's object (a had been on the task since 10 s, its last delivery
    # at 45 s): a takeover after φ = 90 s, which ALLIANCE calls for
    a = ActiveSpan("a", "move-spill-right", "move-spill-right", 10.0, 200.0, "acquiesce_psi")
    b = ActiveSpan("b", "move-spill-right", "move-spill-right", 140.0, 230.0, "done")
    ok, ev = one_robot_per_spill(run([left, a, b], [45.0]))  # type: ignore[arg-type]
    assert ok and ev["takeovers"]["move-spill-right"][0][:2] == ("a", "b")
    # the same, but a delivered at 100 s: b came only 40 s into a's new object
    ok, _ = one_robot_per_spill(run([left, a, b], [45.0, 100.0]))  # type: ignore[arg-type]
    assert not ok
