"""The authors' harness (robot_agent.testing): a behavior's context at one tick, and one
robot's real agent ticked on scripted frames, in this process, with no bus or world."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Any

import pytest

from alliance_net.messages import MissionEvent
from robot_agent.behavior import Blackboard, Context
from robot_agent.testing import Robot, context
from tests.plugin_site import HERE


class Counting(Blackboard):
    def __init__(self) -> None:
        self.starts = 0
        self.updates = 0

    def start(self, ctx: Context[Any]) -> None:
        self.starts += 1

    def update(self, ctx: Context[Any]) -> None:
        self.updates += 1


def test_a_context_starts_the_blackboard_once_and_updates_it_every_tick() -> None:
    board = Counting()
    emitted: list[tuple[str, dict[str, Any]]] = []
    for n in range(1, 4):
        ctx = context(board, now=0.1 * n, tick=n, pose=(1.0, 2.0, 0.0), emitted=emitted)
    assert (board.starts, board.updates) == (1, 3)
    ctx.emit("seen", {"x": 1})
    assert emitted == [("seen", {"x": 1})]
    assert ctx.frame.pose is not None and ctx.frame.pose.y == 2.0
    assert all(v == float("inf") for v in ctx.ir.values())  # no reading given: nothing seen


def test_a_context_refuses_an_ir_ray_its_body_does_not_have() -> None:
    with pytest.raises(ValueError, match="no IR rays \\['ir:nowhere'\\]"):
        context(Counting(), ir={"ir:nowhere": 0.2})


@pytest.fixture
def toy(tmp_path: Path) -> tuple[str, str]:
    """The toy mission of docs/writing-a-mission.md, its behaviors registered here."""
    sys.path.insert(0, str(HERE))
    try:
        importlib.import_module("toy_mission.behaviors")
    finally:
        sys.path.remove(str(HERE))
    return str(HERE / "toy_mission" / "mission.toml"), str(HERE / "toy_mission" / "world.toml")


def test_a_robot_of_the_toy_mission_activates_its_set_and_drives(toy: tuple[str, str]) -> None:
    mission, world = toy
    r = Robot(mission, "scout", world=world)
    first = r.tick(pose=(1.0, 1.5, 0.0))
    assert first.feedback == {"go-to-goal": True} and first.active is None
    assert first.command.seq == 1 and first.command.left == first.command.right == 0.0
    ticks = r.run(2.0, pose=(1.0, 1.5, 0.0))
    # wait_fast = 1 s: the motivation reaches θ after about a second of feedback
    became = next(t for t in ticks if t.active == "go-to-goal")
    assert 0.9 <= became.trace.now <= 1.2
    assert ticks[-1].command.left > 0 and ticks[-1].command.task == "go-to-goal"
    assert any(b.robot == "scout" for t in ticks for b in t.broadcasts)  # its activity
    done = r.tick(pose=(3.0, 1.5, 0.0))  # at the goal: the set says done
    assert done.trace.end_reason is not None and done.trace.end_reason.value == "done"
    assert r.board.arrived and not r.tick(pose=(3.0, 1.5, 0.0)).feedback["go-to-goal"]


def test_a_robot_hears_what_its_teammates_broadcast(toy: tuple[str, str]) -> None:
    mission, world = toy
    r = Robot(mission, "scout", world=world)
    r.tick(pose=(1.0, 1.5, 0.0))
    r.hear(MissionEvent(robot="other", kind="hello", seq=1, sim_time=0.1))
    r.tick(pose=(1.0, 1.5, 0.0))
    # a robot the world does not name, in a closed team: counted and dropped
    assert r.agent.counters["strangers"] == 1


def test_a_shipped_missions_robot_is_ticked_with_its_decoded_arguments() -> None:
    r = Robot("box_pushing", "r2-left")
    t = r.tick(pose=(0.6, 2.0, 0.0))
    assert set(t.feedback) == set(r.sets) and t.command.robot == "r2-left"
    assert type(r.agent.args).__name__ == "BeliefsArgs"  # ctx.args: the blackboard's Struct


def test_the_guides_example_of_one_set_at_one_tick(toy: tuple[str, str]) -> None:
    """docs/writing-a-mission.md, section 10, as written there."""
    from robot_agent.behavior import Status
    from robot_agent.testing import arguments

    behaviors = importlib.import_module("toy_mission.behaviors")
    board = behaviors.Seen()
    s = behaviors.GoTo("go", "go", arguments(behaviors.GoToArgs, goal=[3.0, 1.5]))
    assert s.args.goal == (3.0, 1.5) and s.args.speed == 0.3
    ctx = context(board, now=0.1, pose=(3.0, 1.5, 0.0), body="R-2")
    assert s.step(ctx).status == Status.DONE and board.arrived
    far = context(behaviors.Seen(), now=0.1, pose=(1.0, 1.5, 0.0), body="R-2")
    assert s.step(far).status == Status.RUNNING
