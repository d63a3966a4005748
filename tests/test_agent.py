"""The robot agent's loop on an in-memory bus: frames in, commands and broadcasts out."""

from __future__ import annotations

import itertools
import threading
from pathlib import Path

import msgspec
import pytest

from alliance_net.bus.base import Member
from alliance_net.bus.memory import MemoryBus, MemoryHub
from alliance_net.keys import Keys
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    MissionEvent,
    MotivationTrace,
    Pose,
    SensorFrame,
)
from alliance_net.waiting import wait_until
from robot_agent.agent import Agent
from robot_agent.memory import Memory, load_memory, save_memory
from robot_agent.mission import load_mission


def frame(seq: int, t: float, x: float = 1.64) -> SensorFrame:
    return SensorFrame(
        robot="r2-left",
        seq=seq,
        sim_time=t,
        pose=Pose(x, 2.95, 0.0),
        ir=(float("inf"), float("inf"), 0.02, 0.02) + (float("inf"),) * 4,  # fingers on the box
        bump=(False,) * 4,
    )


def setup(tmp_path: Path) -> tuple[Agent, MemoryBus, dict[str, list[object]]]:
    hub, keys = MemoryHub(), Keys("agent-test")
    world = MemoryBus(hub, keys, Member("world", "world"))
    agent_bus = MemoryBus(hub, keys, Member("agent", "r2-left"))
    agent = Agent(load_mission("box_pushing"), "r2-left", agent_bus, tmp_path)
    got: dict[str, list[object]] = {"cmd": [], "activity": [], "trace": [], "event": []}
    world.subscribe(
        keys.key("robot/*/cmd"), ActuatorCommand, lambda _k, m, _s: got["cmd"].append(m)
    )
    world.subscribe(
        keys.key("robot/*/activity"), Activity, lambda _k, m, _s: got["activity"].append(m)
    )
    world.subscribe(
        keys.key("robot/*/trace"), MotivationTrace, lambda _k, m, _s: got["trace"].append(m)
    )
    world.subscribe(
        keys.key("robot/*/event"), MissionEvent, lambda _k, m, _s: got["event"].append(m)
    )
    return agent, world, got


def test_each_frame_gets_a_command_and_the_active_set_is_broadcast(tmp_path: Path) -> None:
    agent, world, got = setup(tmp_path)
    keys = world.keys
    x = 1.64
    for i in range(1, 41):  # 4 sim seconds at 10 Hz
        world.publish(keys.sense("r2-left"), frame(i, i * 0.1, x))
        agent.bus.dispatch(0.0)
        world.dispatch(0.0)
        cmd = got["cmd"][-1]
        if isinstance(cmd, ActuatorCommand) and cmd.left > 0:
            x += 0.01  # the box gives: the robot moves as it pushes
    cmds = [c for c in got["cmd"] if isinstance(c, ActuatorCommand)]
    assert [c.seq for c in cmds] == list(range(1, 41))  # every frame answered
    acts = [a for a in got["activity"] if isinstance(a, Activity)]
    assert acts and {a.task for a in acts} == {"push-left"}
    first = acts[0].sim_time
    assert abs(first - (0.1 + 10.0 / 10.0)) < 0.11  # θ/δ_fast after the first frame
    times = [a.sim_time for a in acts]
    assert all(0.4 < b - a < 0.61 for a, b in itertools.pairwise(times))  # ρ = 2 Hz
    assert any(c.left > 0 for c in cmds)  # pushing: driving forward
    events = [e.data for e in got["event"] if isinstance(e, MissionEvent)]
    assert events[:1] == [{"end": "left", "x": pytest.approx(x), "y": 2.95}]  # where it ended
    assert len(got["trace"]) == 40


def hear_a_teammate(agent: Agent, world: MemoryBus, *also: Activity) -> None:
    """Frame 1 (0.1 s); r2-right's claim on push-right stamped 0.1 s, then ``also`` on
    r2-right's key; frame 2 (0.2 s), at which the agent applies them."""
    keys = world.keys
    mate = MemoryBus(world._hub, keys, Member("agent", "r2-right"))  # type: ignore[attr-defined]
    world.publish(keys.sense("r2-left"), frame(1, 0.1))
    agent.bus.dispatch(0.0)
    claim = Activity(robot="r2-right", task="push-right", behavior_set="push-right", sim_time=0.1)
    for m in (claim, *also):
        mate.publish(keys.activity("r2-right"), m)
    agent.bus.dispatch(0.0)
    world.publish(keys.sense("r2-left"), frame(2, 0.2))
    agent.bus.dispatch(0.0)


def test_a_teammates_broadcast_reaches_the_core(tmp_path: Path) -> None:
    agent, world, _got = setup(tmp_path)
    # a spoofed broadcast (robot and key disagree) is counted and ignored
    hear_a_teammate(agent, world, Activity(robot="r9", task="push-left", behavior_set="x"))
    assert agent.core.claim_count() >= 1
    assert agent.counters["spoofed"] == 1


def test_a_teammates_trial_is_timed_from_the_tick_it_is_heard_at(tmp_path: Path) -> None:
    """Its end is seen a tick after the teammate's own (the event or the world says so at
    the next tick), so its start is taken a tick after too: an equal teammate measures as
    long as the robot's own trials, not a tick longer."""
    agent, world, _got = setup(tmp_path)
    hear_a_teammate(agent, world)
    assert agent.learner.completed("push-right", 4.2) == ("r2-right", pytest.approx(4.0))


def test_a_stranger_and_a_claim_from_the_future_are_refused_and_counted(tmp_path: Path) -> None:
    agent, world, _got = setup(tmp_path)
    keys = world.keys
    ghost = MemoryBus(world._hub, keys, Member("agent", "ghost"))  # type: ignore[attr-defined]
    mate = MemoryBus(world._hub, keys, Member("agent", "r2-right"))  # type: ignore[attr-defined]
    world.publish(keys.sense("r2-left"), frame(1, 0.1))
    agent.bus.dispatch(0.0)
    # a robot the world does not name, on its own key: not a teammate in box pushing
    ghost.publish(
        keys.activity("ghost"),
        Activity(robot="ghost", task="push-right", behavior_set="push-right", sim_time=0.1),
    )
    # a real teammate's name, stamped a million seconds ahead: a claim that never goes stale
    mate.publish(
        keys.activity("r2-right"),
        Activity(robot="r2-right", task="push-right", behavior_set="push-right", sim_time=1e6),
    )
    agent.bus.dispatch(0.0)
    world.publish(keys.sense("r2-left"), frame(2, 0.2))
    agent.bus.dispatch(0.0)
    assert agent.core.claim_count() == 0
    assert agent.counters["strangers"] == 1
    assert agent.counters["from_the_future"] == 1
    stats = agent.bus.stats().counters
    assert stats["refused_strangers"] == 1 and stats["refused_from_the_future"] == 1
    # the same claim stamped now is heard
    mate.publish(
        keys.activity("r2-right"),
        Activity(robot="r2-right", task="push-right", behavior_set="push-right", sim_time=0.2),
    )
    agent.bus.dispatch(0.0)
    world.publish(keys.sense("r2-left"), frame(3, 0.3))
    agent.bus.dispatch(0.0)
    assert agent.core.claim_count() >= 1


def test_a_mission_with_an_open_team_hears_a_robot_it_does_not_know(tmp_path: Path) -> None:
    hub, keys = MemoryHub(), Keys("agent-open")
    world = MemoryBus(hub, keys, Member("world", "world"))
    mission = load_mission("box_pushing")
    mission.spec = msgspec.structs.replace(mission.spec, open_team=True)
    agent = Agent(mission, "r2-left", MemoryBus(hub, keys, Member("agent", "r2-left")), tmp_path)
    newcomer = MemoryBus(hub, keys, Member("agent", "r2-new"))
    world.publish(keys.sense("r2-left"), frame(1, 0.1))
    agent.bus.dispatch(0.0)
    newcomer.publish(
        keys.activity("r2-new"),
        Activity(robot="r2-new", task="push-right", behavior_set="push-right", sim_time=0.1),
    )
    agent.bus.dispatch(0.0)
    world.publish(keys.sense("r2-left"), frame(2, 0.2))
    agent.bus.dispatch(0.0)
    assert agent.counters["strangers"] == 0
    assert agent.core.claim_count() >= 1


def test_a_silent_world_stops_the_body_and_knowledge_is_saved_on_exit(tmp_path: Path) -> None:
    agent, world, got = setup(tmp_path)
    keys = world.keys
    for i in range(1, 4):
        world.publish(keys.sense("r2-left"), frame(i, i * 0.1))
    runner = threading.Thread(target=agent.run)
    runner.start()
    try:
        stopped = lambda: any(isinstance(c, ActuatorCommand) and c.seq == -1 for c in got["cmd"])  # noqa: E731
        assert wait_until(lambda: (world.dispatch(0.0), stopped())[1], 20.0)
        assert agent.waiting
        world.publish(keys.sense("r2-left"), frame(4, 0.4))  # the world comes back
        assert wait_until(lambda: not agent.waiting, 20.0)
    finally:
        agent.stop_event.set()
        runner.join(20)
    saved = tmp_path / "box_pushing-r2-left.json"
    assert saved.exists()
    assert msgspec.json.decode(saved.read_bytes())["robot"] == "r2-left"


def test_events_go_out_event_copies_times_and_count_once_and_a_late_one_is_ignored(
    tmp_path: Path,
) -> None:
    agent, world, got = setup(tmp_path)
    keys = world.keys
    spec = agent.mission.spec
    assert (spec.event_copies, spec.event_spacing) == (3, 0.3)  # the box pushing mission's
    for i in range(1, 61):  # 6 sim seconds: the first push (2 s) is over at about 3.2 s
        world.publish(keys.sense("r2-left"), frame(i, i * 0.1))
        agent.bus.dispatch(0.0)
        world.dispatch(0.0)
    sent = [e for e in got["event"] if isinstance(e, MissionEvent)]
    assert len(sent) == 3 and all(e == sent[0] for e in sent), sent  # three identical copies

    # a teammate's event arrives three times: the agent counts it once
    mate = MemoryBus(world._hub, keys, Member("agent", "r2-right"))  # type: ignore[attr-defined]
    pushed = MissionEvent(
        robot="r2-right", kind="pushed", seq=7, sim_time=6.1, data={"end": "right"}
    )
    for _ in range(3):
        mate.publish(keys.event("r2-right"), pushed)
    agent.bus.dispatch(0.0)
    world.publish(keys.sense("r2-left"), frame(62, 6.2))
    agent.bus.dispatch(0.0)
    assert agent.counters["event_copies"] == 2
    assert agent.board.last_pushed == "right"
    # an older event that arrives late (delayed on the way) does not undo the newer one
    late = MissionEvent(robot="r2-right", kind="pushed", seq=6, sim_time=5.0, data={"end": "left"})
    mate.publish(keys.event("r2-right"), late)
    agent.bus.dispatch(0.0)
    world.publish(keys.sense("r2-left"), frame(63, 6.3))
    agent.bus.dispatch(0.0)
    assert agent.board.last_pushed == "right"


def test_a_silent_world_stops_the_body_after_the_timeout_on_the_agents_clock(
    tmp_path: Path,
) -> None:
    from alliance_net.testing.fake_clock import FakeClock

    hub, keys = MemoryHub(), Keys("agent-silence")
    world = MemoryBus(hub, keys, Member("world", "world"))
    clock = FakeClock(100.0)
    bus = MemoryBus(hub, keys, Member("agent", "r2-left"), clock=clock)
    agent = Agent(load_mission("box_pushing"), "r2-left", bus, tmp_path, clock=clock)
    cmds: list[ActuatorCommand] = []
    world.subscribe(keys.key("robot/*/cmd"), ActuatorCommand, lambda _k, m, _s: cmds.append(m))
    world.publish(keys.sense("r2-left"), frame(1, 0.1))
    bus.dispatch(0.0)
    world.dispatch(0.0)
    assert [c.seq for c in cmds] == [1] and not agent.waiting
    timeout = agent.mission.spec.silence_timeout
    clock.advance(timeout * 0.9)
    assert not agent.check_silence()
    clock.advance(timeout * 0.2)
    assert agent.check_silence()
    assert not agent.check_silence()  # once
    world.dispatch(0.0)
    assert cmds[-1].seq == -1 and (cmds[-1].left, cmds[-1].right) == (0.0, 0.0)


def test_a_restarted_agent_recalls_its_memory_of_the_same_run_only(tmp_path: Path) -> None:
    agent, world, _got = setup(tmp_path)
    keys = world.keys
    x = 1.64
    for i in range(1, 41):
        world.publish(keys.sense("r2-left"), frame(i, i * 0.1, x))
        agent.bus.dispatch(0.0)
        world.dispatch(0.0)
        x += 0.01
    path = tmp_path / "box_pushing-r2-left.memory.json"
    assert path.exists()
    before = agent.board.start_pose
    assert before is not None
    agent.bus.close()

    def restart(fleet: str) -> Agent:
        hub = MemoryHub()
        k = Keys(fleet)
        w = MemoryBus(hub, k, Member("world", "world"))
        again = Agent(
            load_mission("box_pushing"),
            "r2-left",
            MemoryBus(hub, k, Member("agent", "r2-left")),
            tmp_path,
        )
        w.publish(k.sense("r2-left"), frame(500, 50.0, 3.0))  # far from where it was
        again.bus.dispatch(0.0)
        return again

    again = restart(keys.fleet)
    assert again.counters.get("recalled") == 1
    assert again.board.start_pose == before  # its own measure of the box, kept
    assert again.board.at is None  # which end it stands at, it works out anew
    other = restart("another-fleet")  # another run: nothing comes back
    assert "recalled" not in other.counters
    assert other.board.start_pose is None


def test_memory_of_another_fleet_a_later_time_or_a_bad_file_is_not_read(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    save_memory(path, Memory(fleet="f", robot="r", sim_time=20.0, memory={"a": 1}))
    assert load_memory(path, "f", "r", 30.0) == {"a": 1}
    assert load_memory(path, "g", "r", 30.0) is None
    assert load_memory(path, "f", "q", 30.0) is None
    assert load_memory(path, "f", "r", 10.0) is None  # written later than now: an older run
    path.write_text("{not json")
    assert load_memory(path, "f", "r", 30.0) is None
    assert load_memory(tmp_path / "none.json", "f", "r", 30.0) is None


def lockstep_frame(seq: int, t: float) -> SensorFrame:
    return msgspec.structs.replace(frame(seq, t), lockstep=True)


def test_in_lockstep_the_inbox_comes_in_the_frame_and_the_outbox_goes_in_the_answer(
    tmp_path: Path,
) -> None:
    """The world is the radio: a teammate's broadcast on the bus does not reach a lockstep
    agent, what its frame brings does; what it broadcasts goes out on its own keys and in
    its answer to the frame it broadcast it at, and only there."""
    agent, world, got = setup(tmp_path)
    keys = world.keys
    mate = MemoryBus(world._hub, keys, Member("agent", "r2-right"))  # type: ignore[attr-defined]
    world.publish(keys.sense("r2-left"), lockstep_frame(1, 0.1))
    agent.bus.dispatch(0.0)
    claim = Activity(robot="r2-right", task="push-right", behavior_set="push-right", sim_time=0.1)
    mate.publish(keys.activity("r2-right"), claim)  # over the bus: not the lockstep radio
    world.publish(keys.sense("r2-left"), lockstep_frame(2, 0.2))
    agent.bus.dispatch(0.0)
    assert agent.core.claim_count() == 0
    inbox = msgspec.structs.replace(lockstep_frame(3, 0.3), inbox=(claim,))
    world.publish(keys.sense("r2-left"), inbox)
    agent.bus.dispatch(0.0)
    assert agent.core.claim_count() > 0
    for i in range(4, 31):  # a thaw after a gap changes nothing: the world kept what was sent
        world.publish(keys.sense("r2-left"), lockstep_frame(i + (5 if i > 20 else 0), i * 0.1))
        agent.bus.dispatch(0.0)
    world.dispatch(0.0)
    cmds = [c for c in got["cmd"] if isinstance(c, ActuatorCommand)]
    carried = [(c.sim_time, a) for c in cmds for a in c.outbox]
    published = [a for a in got["activity"] if isinstance(a, Activity) and a.robot == "r2-left"]
    assert published and [a for _t, a in carried] == published
    assert all(a.sim_time == t for t, a in carried)  # each in the answer of its own tick


def test_a_frame_sent_again_gets_the_answer_it_got_before(tmp_path: Path) -> None:
    """The world sends a frame again when its answer is late (lost, or the agent's
    subscription came late): the agent answers it with the same answer, and does not tick
    twice."""
    agent, world, got = setup(tmp_path)
    keys = world.keys
    for i in range(1, 16):
        world.publish(keys.sense("r2-left"), lockstep_frame(i, i * 0.1))
        agent.bus.dispatch(0.0)
    world.publish(keys.sense("r2-left"), lockstep_frame(15, 1.5))
    agent.bus.dispatch(0.0)
    world.dispatch(0.0)
    cmds = [c for c in got["cmd"] if isinstance(c, ActuatorCommand)]
    assert [c.seq for c in cmds[-2:]] == [15, 15] and cmds[-1] == cmds[-2]
    assert len(got["trace"]) == 15
    assert agent.counters["frames_again"] == 1


def test_an_agent_and_a_recorder_stop_once_the_world_has_left_for_good(tmp_path: Path) -> None:
    from alliance_net.recorder import Recorder
    from alliance_net.testing.fake_clock import FakeClock

    clock = FakeClock()
    hub, keys = MemoryHub(), Keys("world-gone")
    world = MemoryBus(hub, keys, Member("world", "world"), clock=clock)
    world.declare_alive()
    agent_bus = MemoryBus(hub, keys, Member("agent", "r2-left"), clock=clock)
    agent = Agent(
        load_mission("box_pushing"), "r2-left", agent_bus, tmp_path, clock, exit_without_world=60
    )
    rec_bus = MemoryBus(hub, keys, Member("recorder", "recorder"), clock=clock)
    recorder = Recorder(rec_bus, tmp_path / "rec", exit_without_world=60)
    patient = Agent(
        load_mission("box_pushing"),
        "r2-right",
        MemoryBus(hub, keys, Member("agent", "r2-right"), clock=clock),
        tmp_path,
        clock,
    )
    for b in (agent_bus, rec_bus, patient.bus):
        b.dispatch(0.0)
    assert agent.world_presence.seen and not agent.world_gone()
    world.close()  # the world process ends; nobody starts it again
    for b in (agent_bus, rec_bus, patient.bus):
        b.dispatch(0.0)
    clock.advance(59.0)
    assert not agent.world_gone()
    clock.advance(2.0)
    assert agent.world_gone()
    assert not patient.world_gone()  # 0: waits for ever, as a launcher's agents do
    agent.run()  # returns at once: the world has been gone for 61 s
    recorder.run()
    assert (tmp_path / "rec" / "record.bin").exists()
