"""The baton passing mission (the baton passing paper): the world's hand-over physics and dispenser, the
map every robot is given, and the relay decided tick by tick in one process. The three
scenarios run as fleets of real processes in test_chaos.py."""

from __future__ import annotations

import math
from typing import Any

import pytest
from inproc_team import InProcessTeam

from alliance_net.errors import ConfigError
from alliance_net.messages import ActuatorCommand, MissionEvent, WorldFault
from alliance_net.worlds.spec import world_from_data
from missions.baton_passing.behaviors import Layout
from missions.baton_passing.world_parts import HandOut
from world_server.world import World


def two_nomads(**extra: Any) -> World:
    """Two Nomads face to face across a fence at x = 3 (a dock at y = 1.5), a start zone
    round the first, and one pending baton the start's dispenser hands out."""
    data: dict[str, Any] = {
        "name": "test",
        "arena": {"width": 6.0, "height": 3.0},
        "barriers": [{"start": [3.0, 0.0], "end": [3.0, 3.0]}],
        "robots": [
            {"id": "a", "body": "Nomad", "position": [2.66, 1.5], "heading": 0.0},
            {"id": "b", "body": "Nomad", "position": [3.6, 1.5], "heading": 180.0},
        ],
        "zones": [
            {"name": "start", "kind": "start", "center": [2.66, 1.5], "size": [0.3, 0.3]},
            {"name": "bin", "kind": "goal", "center": [5.5, 1.5], "size": [0.8, 0.8]},
        ],
        "objects": [
            {
                "name": "baton-1",
                "kind": "baton",
                "position": [0.5, 0.5],
                "size": [0.04, 0.04],
                "mass": 0.2,
                "graspable": True,
                "handover": True,
                "pending": True,
            }
        ],
        "dispensers": [{"zone": "start", "objects": "baton", "delay": 1.0, "return_after": 5.0}],
        "objectives": [{"kind": "deliver", "name": "bin", "objects": "baton", "zone": "bin"}],
    }
    data.update(extra)
    return World(world_from_data(data, "<test>"))


def handed(w: World) -> list[tuple[float, str, str]]:
    """(sim time, robot, object) of every baton the world's dispenser handed out."""
    return next(p for p in w.parts if isinstance(p, HandOut)).handed


def run(w: World, seconds: float, **cmds: ActuatorCommand) -> None:
    end = w.sim_time + seconds
    while w.sim_time < end - 1e-9:
        for c in cmds.values():
            w.command(c)
        w.step()


def cmd(robot: str, v: float = 0.0, gripper: str = "hold") -> ActuatorCommand:
    return ActuatorCommand(robot=robot, left=v, right=v, gripper=gripper)


def test_the_dispenser_hands_a_baton_to_a_robot_that_asks_from_the_start_zone() -> None:
    w = two_nomads()
    assert "baton-1" not in w.objects and w.truth().progress["bin.total"] == 1.0
    assert w.hear_event("b", "ask", 0.0) is None  # b stands outside the start zone
    assert w.hear_event("a", "ask", 0.0) == "ask at start"
    run(w, 0.9, a=cmd("a"))
    assert "baton-1" not in w.objects  # handed over a delay after the ask
    run(w, 0.2, a=cmd("a"))
    assert "baton-1" in w.objects and handed(w)[0][1:] == ("a", "baton-1")
    assert w.frame("a").beam  # between its fingers
    assert w.hear_event("a", "ask", w.sim_time) is None  # nothing left to hand out


def test_an_ask_heard_late_is_answered_a_delay_after_it_was_made() -> None:
    """The world hears a robot's event a step or two after the robot sent it, as the
    machine goes: the answer comes a delay after the ask's own stamp, so the baton appears
    at the same step however late the ask was heard (a loaded run of baton_two_robots
    parted there)."""
    on_time, late = two_nomads(), two_nomads()
    on_time.hear_event("a", "ask", 0.0)
    run(late, 0.2, a=cmd("a"))
    late.hear_event("a", "ask", 0.0)  # heard two steps after it was sent
    for w in (on_time, late):
        run(w, 1.1 - w.sim_time, a=cmd("a"))
    assert handed(on_time) == handed(late) and handed(on_time)


def test_a_baton_held_over_a_fence_is_taken_by_the_robot_on_the_other_side() -> None:
    w = two_nomads()
    w.hear_event("a", "ask", 0.0)
    run(w, 1.1, a=cmd("a"))
    run(w, 0.2, a=cmd("a", gripper="close"))
    held = w.objects["baton-1"]
    assert held.holders == ["a"]
    assert held.body.position.x > 3.0  # a carried baton is clear of the fence, over it
    # b drives at the dock until its beam breaks, closes; then a lets go
    for _ in range(400):
        if w.frame("b").beam:
            break
        run(w, 0.05, b=cmd("b", 0.05))
    assert w.frame("b").beam
    run(w, 0.2, b=cmd("b", gripper="close"))
    assert held.holders == ["a", "b"]
    run(w, 0.2, a=cmd("a", gripper="open"))
    assert held.holders == ["b"] and w.robots["a"].held is None
    run(w, 2.0, b=cmd("b", -0.2))  # b backs off with it, over the fence
    assert held.body.position.x > 3.1 and held.holders == ["b"]


def test_no_ir_sees_a_carried_baton() -> None:
    w = two_nomads(barriers=[])
    w.hear_event("a", "ask", 0.0)
    run(w, 1.1, a=cmd("a"))
    run(w, 0.2, a=cmd("a", gripper="close"))
    assert w.objects["baton-1"].holders == ["a"]
    ring = [r.name for r in w.robots["a"].type.sensors.ir]
    front = w.frame("a").ir[ring.index("ring:0")]
    assert front == pytest.approx(0.44, abs=0.05)  # b 44 cm ahead, not the baton at 12 cm


def test_a_baton_dropped_outside_the_start_and_the_bin_goes_back_to_the_dispenser() -> None:
    w = two_nomads()
    w.hear_event("a", "ask", 0.0)
    run(w, 1.1, a=cmd("a"))
    run(w, 0.2, a=cmd("a", gripper="close"))
    run(w, 1.5, a=cmd("a", -0.4))  # out of the start zone, holding it
    run(w, 0.2, a=cmd("a", gripper="open"))
    assert "baton-1" in w.objects
    run(w, 4.0, a=cmd("a"))
    assert "baton-1" in w.objects  # dropped for less than return_after
    run(w, 2.0, a=cmd("a"))
    assert "baton-1" not in w.objects and w.truth().progress["bin.total"] == 1.0


def test_pending_objects_and_dispensers_are_checked_when_the_world_loads() -> None:
    base = two_nomads().spec
    data = {"name": "t", "arena": {"width": 6.0, "height": 3.0}, "robots": [], "zones": []}
    obj = {
        **{k: getattr(base.objects[0], k) for k in ("name", "kind", "size")},
        "position": [1.0, 1.0],
    }
    with pytest.raises(ConfigError) as e:
        world_from_data(
            {**data, "objects": [{**obj, "pending": True, "graspable": True}]}, "w.toml"
        )
    assert e.value.field == "objects[0].pending"
    with pytest.raises(ConfigError) as e:
        world_from_data(
            {
                **data,
                "objects": [{**obj, "pending": True, "graspable": True}],
                "dispensers": [{"zone": "nowhere", "objects": "baton"}],
            },
            "w.toml",
        )
    assert e.value.field == "dispensers[0].zone"


def test_the_map_routes_through_the_openings_and_knows_the_walls() -> None:
    lay = Layout({})
    assert [lay.bay_of(x) for x in (0.5, 2.9, 3.1, 5.9, 6.5)] == [1, 1, 2, 2, 3]
    route = lay.route((1.0, 1.5), (7.0, 1.5))
    assert route == [(2.3, 3.55), (3.7, 3.55), (5.3, 3.55), (6.7, 3.55), (7.0, 1.5)]
    assert lay.route((4.0, 1.0), (1.0, 1.0)) == [(3.7, 3.55), (2.3, 3.55), (1.0, 1.0)]
    assert lay.route((4.0, 1.0), (5.0, 1.0)) == [(5.0, 1.0)]
    # a ray toward the fence meets it; one through the opening goes on to the far wall
    assert lay.wall_distance((2.0, 1.5), 0.0) == pytest.approx(0.975)
    assert lay.wall_distance((2.0, 3.55), 0.0) == pytest.approx(7.0)  # both openings
    assert lay.wall_distance((2.0, 1.5), math.pi / 2) == pytest.approx(2.5)


def test_three_robots_relay_every_baton_across_both_docks_to_the_bin() -> None:
    team = InProcessTeam("baton_passing", seed=2)
    log: list[MissionEvent] = []
    team.wbus.subscribe(
        team.keys.key("robot/*/event"), MissionEvent, lambda _k, m, _s: log.append(m)
    )
    info = team.run(600.0)
    assert info.complete_at is not None
    kinds = {(m.kind, int(m.data.get("dock", 0))) for m in log}
    assert {("D", 1), ("G", 1), ("R", 1), ("D", 2), ("G", 2), ("R", 2)} <= kinds
    assert not any(m.kind == "around" for m in log)
    heights = {int(m.data["dock"]): m.data["height"] for m in log if m.kind == "D"}
    assert heights[1] != heights[2]  # grasps alternate high and low


def test_two_robots_carry_batons_round_the_empty_bay() -> None:
    team = InProcessTeam("baton_passing", seed=2, world="baton_pair")
    log: list[MissionEvent] = []
    team.wbus.subscribe(
        team.keys.key("robot/*/event"), MissionEvent, lambda _k, m, _s: log.append(m)
    )
    info = team.run(900.0)
    assert info.complete_at is not None
    around = {str(m.data["baton"]) for m in log if m.kind == "around"}
    assert len(around) == 6  # every baton went round the first barrier
    assert all(int(m.data["dock"]) == 2 for m in log if m.kind == "R")


def test_a_spare_takes_up_a_bay_nobody_has_announced_for_a_while() -> None:
    team = InProcessTeam("baton_passing", seed=2)
    spec = team.world.spec.robot("r4")

    def add_spare(t: InProcessTeam) -> None:
        t.world.add_robot("r4", spec.body, spec.position, spec.heading)
        t.start_agent("r4")

    info = team.run(900.0, at={1.0: add_spare, 40.0: lambda t: t.kill("r2", remove_body=True)})
    assert info.complete_at is not None
    took = [(t, task) for t, r, task in info.activations if r == "r4"]
    assert took and took[0][1] == "bay-2" and took[0][0] >= 40.0 + 30.0  # spare_after


def test_a_taker_that_never_grasps_makes_the_giver_go_round_after_its_timeout() -> None:
    """The robot of bay 2 is held where it waits (it announces its bay, but can never
    take): the giver offers at the first dock, hears no G for grasp_timeout, and carries
    the baton round the barrier itself; the baton still reaches the bin."""
    team = InProcessTeam("baton_passing", seed=2)
    log: list[MissionEvent] = []
    team.wbus.subscribe(
        team.keys.key("robot/*/event"), MissionEvent, lambda _k, m, _s: log.append(m)
    )
    hold = WorldFault(id="h", kind="hold", robot="r2")
    team.run(100.0, at={15.0: lambda t: t.world.apply_fault(hold)})
    offers = [m.sim_time for m in log if m.kind == "D" and int(m.data["dock"]) == 1]
    around = [m.sim_time for m in log if m.kind == "around" and int(m.data["barrier"]) == 1]
    assert offers and around
    assert around[0] - offers[0] >= 30.0  # grasp_timeout, then the way round
    assert not any(m.kind == "G" and int(m.data["dock"]) == 1 for m in log)
    assert any(m.kind == "binned" for m in log)
