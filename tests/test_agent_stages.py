"""The agent's tick stage by stage (frame → inbox → beliefs → feedback → motivation →
behavior → command → outbox → answer), each called on its own, on an in-memory bus."""

from __future__ import annotations

from pathlib import Path

import msgspec

from alliance_net.bus.memory import MemoryBus
from alliance_net.core.trace import EndReason, TickTrace
from alliance_net.messages import Activity, ActuatorCommand, MissionEvent
from robot_agent.agent import Agent
from robot_agent.behavior import Command, Status, Step
from robot_agent.radio import PeerRadio, WorldRadio
from tests.test_agent import frame, lockstep_frame, setup


def started(
    tmp_path: Path, lockstep: bool = True
) -> tuple[Agent, MemoryBus, dict[str, list[object]]]:
    """An agent that has taken its first frame (so its radio is chosen)."""
    agent, world, got = setup(tmp_path)
    first = lockstep_frame(1, 0.1) if lockstep else frame(1, 0.1)
    world.publish(world.keys.sense("r2-left"), first)
    agent.bus.dispatch(0.0)
    world.dispatch(0.0)
    return agent, world, got


def until_active(agent: Agent) -> tuple[float, TickTrace]:
    """Motivate the agent's sets (every feedback on) tick by tick until one is active."""
    feedback = {n: True for n in agent.sets}
    t, trace = 0.2, None
    while (trace is None or trace.active is None) and t < 60.0:
        t += 0.1
        agent.now = t
        trace = agent._motivate(agent._context(lockstep_frame(int(t * 10), t)), feedback)
    assert trace is not None and trace.active is not None
    return t, trace


def claim(robot: str, t: float) -> Activity:
    return Activity(robot=robot, task="push-right", behavior_set="push-right", sim_time=t)


def test_frame_the_first_chooses_the_radio_a_spoofed_or_old_one_is_refused(tmp_path: Path) -> None:
    agent, _world, _got = started(tmp_path)
    assert isinstance(agent.radio, WorldRadio)
    assert not agent._accept(msgspec.structs.replace(lockstep_frame(5, 0.5), robot="r2-right"))
    assert agent.counters["spoofed"] == 1
    assert not agent._accept(lockstep_frame(0, 0.0))
    assert agent.counters["stale_frames"] == 1
    peer, _w, _g = started(tmp_path / "peer", lockstep=False)
    assert isinstance(peer.radio, PeerRadio)


def test_inbox_a_lockstep_frame_brings_the_teammates_broadcasts(tmp_path: Path) -> None:
    agent, _world, _got = started(tmp_path)
    mine = Activity(robot="r2-left", task="push-left", behavior_set="push-left", sim_time=0.1)
    f = msgspec.structs.replace(lockstep_frame(2, 0.2), inbox=(claim("r2-right", 0.1), mine))
    assert agent._receive(f) == [(0.1, claim("r2-right", 0.1))]  # not its own


def test_beliefs_teammates_claims_reach_the_core_strangers_and_forgeries_do_not(
    tmp_path: Path,
) -> None:
    agent, _world, _got = started(tmp_path)
    agent._hear([(0.1, claim("ghost", 0.1)), (1e6, claim("r2-right", 1e6))], 0.2)
    assert agent.core.claim_count() == 0
    assert agent.counters["strangers"] == 1 and agent.counters["from_the_future"] == 1
    event = MissionEvent(robot="r2-right", kind="pushed", seq=1, sim_time=0.1)
    agent._hear([(0.1, claim("r2-right", 0.1)), (0.1, event), (0.1, event)], 0.2)
    assert agent.core.claim_count() > 0
    assert [e[2] for e in agent._events] == ["pushed"]  # a copy counts once
    assert agent.counters["event_copies"] == 1


def test_beliefs_the_blackboard_starts_on_the_first_tick_and_updates_on_every_one(
    tmp_path: Path,
) -> None:
    agent, _world, _got = started(tmp_path)
    calls: list[str] = []
    board = agent.board
    board.start = lambda ctx: calls.append("start")  # type: ignore[method-assign]
    board.update = lambda ctx: calls.append("update")  # type: ignore[method-assign]
    agent.tick_count = 1
    agent._believe(agent._context(lockstep_frame(2, 0.2)))
    agent.tick_count = 2
    agent._believe(agent._context(lockstep_frame(3, 0.3)))
    assert calls == ["start", "update", "update"]


def test_feedback_a_set_whose_feedback_goes_off_has_seen_its_task_done(tmp_path: Path) -> None:
    agent, _world, _got = started(tmp_path)
    ctx = agent._context(lockstep_frame(2, 0.2))
    name, s = next(iter(agent.sets.items()))
    seen: list[str] = []
    agent._completed = lambda task: seen.append(task)  # type: ignore[method-assign]
    agent._feedback = {n: True for n in agent.sets}
    for other in agent.sets.values():
        other.applicable = lambda ctx: True  # type: ignore[method-assign]
    s.applicable = lambda ctx: False  # type: ignore[method-assign]
    feedback = agent._sense(ctx)
    assert feedback[name] is False and seen == [s.task]


def test_motivation_an_activation_runs_the_sets_activate_hook(tmp_path: Path) -> None:
    agent, _world, _got = started(tmp_path)
    ctx = agent._context(lockstep_frame(2, 0.2))
    feedback = {n: True for n in agent.sets}
    activated: list[str] = []
    for name, s in agent.sets.items():
        s.activate = lambda ctx, name=name: activated.append(name)  # type: ignore[method-assign]
    t = 0.2
    while not activated and t < 60.0:  # motivation grows at δ_fast until θ
        t += 0.1
        agent.now = t
        trace = agent._motivate(agent._context(lockstep_frame(int(t * 10), t)), feedback)
    assert activated and trace.activated == activated[0]
    assert ctx.robot == "r2-left"


def test_behavior_a_set_that_says_done_ends_in_the_same_tick(tmp_path: Path) -> None:
    agent, _world, _got = started(tmp_path)
    t, trace = until_active(agent)
    active = agent.sets[trace.active]
    active.step = lambda ctx: Step.done(Command(0.1, 0.1))  # type: ignore[method-assign]
    ended, command, _suppressed = agent._behave(agent._context(lockstep_frame(999, t)), trace)
    assert ended.end_reason is EndReason.DONE and ended.active is None
    assert command == Command(0.1, 0.1)
    assert Status.DONE.value == "done"


def test_command_the_competences_adjust_what_the_set_does_not_suppress(tmp_path: Path) -> None:
    agent, _world, _got = started(tmp_path)
    ctx = agent._context(lockstep_frame(2, 0.2))
    names = [c.registry_name for c in agent.competences]
    assert names, "box pushing's R-2 has competences"
    for c in agent.competences:
        c.adjust = lambda ctx, cmd: Command(cmd.left + 1.0, cmd.right)  # type: ignore[method-assign]
    assert agent._adjust(ctx, Command.stop(), ()).left == len(names)
    assert agent._adjust(ctx, Command.stop(), tuple(names)).left == 0.0


def test_outbox_and_answer_the_broadcast_rides_in_the_answer_to_its_frame(tmp_path: Path) -> None:
    agent, world, got = started(tmp_path)
    t, trace = until_active(agent)
    agent._broadcast(trace)
    agent._broadcast(trace)  # at rate ρ: not twice in one tick
    f = lockstep_frame(int(t * 10), t)
    agent._answer(f, Command(0.2, 0.2), trace.active_task)
    world.dispatch(0.0)
    answer = got["cmd"][-1]
    assert isinstance(answer, ActuatorCommand) and answer.seq == f.seq
    assert [a.task for a in answer.outbox] == [trace.active_task]
    assert [a.task for a in got["activity"] if isinstance(a, Activity)] == [trace.active_task]
