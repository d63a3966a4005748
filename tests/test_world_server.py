"""The world server as a real process, driven by a client over Zenoh."""

from __future__ import annotations

import signal
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import msgspec
import pytest

from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig, free_tcp_endpoint
from alliance_net.bus.memory import MemoryBus, MemoryHub
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.keys import Keys
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    Clock,
    MissionEvent,
    SensorFrame,
    WorldControl,
    WorldEvent,
    WorldFault,
    WorldHeal,
    WorldTruth,
)
from alliance_net.testing.fake_clock import FakeClock
from alliance_net.waiting import wait_until
from alliance_net.worlds import objectives
from alliance_net.worlds.spec import find_world
from world_server.server import WorldServer


@pytest.fixture
def server() -> Iterator[tuple[subprocess.Popen[str], Keys, str]]:
    keys = Keys(f"world-{uuid.uuid4().hex[:8]}")
    endpoint = free_tcp_endpoint()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "alliance_app",
            "world",
            "box_pushing",
            "--fleet",
            keys.fleet,
            "--listen",
            endpoint,
            "--time-scale",
            "2",
            "--start-timeout",
            "1",
        ],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        yield proc, keys, endpoint
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
        assert proc.stderr is not None
        proc.stderr.close()


def test_a_client_gets_its_frames_commands_its_body_and_sees_it_move(
    server: tuple[subprocess.Popen[str], Keys, str],
) -> None:
    proc, keys, endpoint = server
    bus = ZenohBus(keys, Member("agent", "r2-left"), BusConfig(connect=(endpoint,)))
    try:
        frames: list[SensorFrame] = []
        others: list[str] = []
        clocks: list[float] = []
        truths: list[WorldTruth] = []
        bus.subscribe(keys.sense("r2-left"), SensorFrame, lambda _k, f, _s: frames.append(f))
        bus.subscribe(
            keys.key("world/*/sense"), SensorFrame, lambda _k, f, _s: others.append(f.robot)
        )
        bus.subscribe(keys.clock, Clock, lambda _k, c, _s: clocks.append(c.sim_time))
        bus.subscribe(keys.world_truth, WorldTruth, lambda _k, t, _s: truths.append(t))
        assert wait_until(lambda: (bus.dispatch(0.05), len(frames) >= 3)[1], 30.0)
        assert all(f.robot == "r2-left" for f in frames)
        assert {"r2-left", "r2-right"} <= set(others)
        start = frames[-1].pose
        assert start is not None
        # drive away from the box (backwards) for 2 sim seconds, answering each frame
        t_end = frames[-1].sim_time + 2.0

        def drive() -> bool:
            bus.dispatch(0.05)
            f = frames[-1]
            bus.publish(
                keys.cmd("r2-left"),
                ActuatorCommand(robot="r2-left", seq=f.seq, left=-0.2, right=-0.2),
            )
            return f.sim_time >= t_end

        assert wait_until(drive, 30.0, interval=0.0)
        end = frames[-1].pose
        assert end is not None
        assert start.x - end.x == pytest.approx(0.4, abs=0.12)  # 0.2 m/s for 2 s, noisy pose
        assert clocks == sorted(clocks) and clocks[-1] > 1.0
        assert truths and "box.displacement" in truths[-1].progress
    finally:
        bus.close()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 0


def test_world_faults_over_the_bus_are_applied_healed_and_recorded(
    server: tuple[subprocess.Popen[str], Keys, str],
) -> None:
    _proc, keys, endpoint = server
    bus = ZenohBus(keys, Member("chaos", "chaos"), BusConfig(connect=(endpoint,)))
    try:
        events: list[WorldEvent] = []
        frames: list[SensorFrame] = []
        bus.subscribe(keys.world_events, WorldEvent, lambda _k, e, _s: events.append(e))
        bus.subscribe(keys.sense("r2-left"), SensorFrame, lambda _k, f, _s: frames.append(f))
        assert wait_until(lambda: (bus.dispatch(0.05), bool(frames))[1], 30.0)
        bus.publish(
            keys.chaos_world,
            WorldFault(id="dead-ir", kind="sensor_off", robot="r2-left", sensor="ir"),
        )
        assert wait_until(lambda: (bus.dispatch(0.05), bool(events))[1], 30.0)
        assert (events[0].event, events[0].fault) == ("applied", "dead-ir")
        n = len(frames)
        assert wait_until(lambda: (bus.dispatch(0.05), len(frames) > n + 2)[1], 30.0)
        assert all(x == float("inf") for x in frames[-1].ir)
        bus.publish(keys.chaos_world, WorldHeal(ids=("dead-ir",)))
        assert wait_until(lambda: (bus.dispatch(0.05), len(events) >= 2)[1], 30.0)
        assert (events[1].event, events[1].fault) == ("healed", "dead-ir")
        bus.publish(keys.chaos_world, WorldFault(id="x", kind="hold", robot="nobody"))
        assert wait_until(lambda: (bus.dispatch(0.05), len(events) >= 3)[1], 30.0)
        assert events[2].event == "rejected"
    finally:
        bus.close()


def test_in_lockstep_time_waits_for_the_agent_of_a_robot_added_mid_run() -> None:
    """A body added while the world runs (a replacement) holds lockstep time until its agent
    answers, as at the start; meanwhile the other robots' agents keep answering."""
    keys = Keys(f"world-{uuid.uuid4().hex[:8]}")
    endpoint = free_tcp_endpoint()
    argv = ["world", "box_pushing", "--fleet", keys.fleet, "--listen", endpoint]
    proc = subprocess.Popen(
        [sys.executable, "-m", "alliance_app", *argv, "--time-scale", "0", "--start-timeout", "60"],
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    bus = ZenohBus(keys, Member("agent", "stand-in"), BusConfig(connect=(endpoint,)))
    try:
        latest: dict[str, SensorFrame] = {}
        events: list[WorldEvent] = []
        bus.subscribe(
            keys.key("world/*/sense"), SensorFrame, lambda _k, f, _s: latest.__setitem__(f.robot, f)
        )
        bus.subscribe(keys.world_events, WorldEvent, lambda _k, e, _s: events.append(e))
        answering = {"r2-left", "r2-right"}

        def answer() -> float:
            bus.dispatch(0.02)
            for robot in answering & set(latest):
                f = latest[robot]
                bus.publish(keys.cmd(robot), ActuatorCommand(robot=robot, seq=f.seq))
            return max((f.sim_time for f in latest.values()), default=0.0)

        assert wait_until(lambda: answer() > 3.0, 60.0, interval=0.0)  # lockstep time runs
        bus.publish(
            keys.chaos_world,
            WorldFault(id="add", kind="add_body", robot="genghis", position=(1.0, 1.0)),
        )
        assert wait_until(lambda: (answer(), any(e.fault == "add" for e in events))[1], 60.0)
        assert wait_until(lambda: (answer(), "genghis" in latest)[1], 60.0)
        held = answer()
        for _ in range(100):  # a while of wall time (2 s or more) without genghis answering
            assert answer() - held < 0.5  # (without the wait: about 20 sim s a wall second)
        answering.add("genghis")
        assert wait_until(lambda: answer() > held + 3.0, 60.0, interval=0.0)  # on again
    finally:
        bus.close()
        proc.kill()
        proc.wait(timeout=30)


def test_a_bad_world_file_is_reported_with_its_field(tmp_path: Path) -> None:
    path = tmp_path / "w.toml"
    path.write_text('name = "w"\nrobots = []\n[arena]\nwidth = 0\nheight = 1\n')
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "alliance_app",
            "world",
            str(path),
            "--fleet",
            "bad",
            "--duration",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 2
    assert f"{path}: arena.width: Expected `float` > 0.0" in out.stderr


def test_real_time_pacing_follows_the_servers_clock() -> None:
    """At time scale 2, one sim second takes half a second of the clock the server is
    given (a fake one here, which moves only when the server sleeps on it)."""
    clock = FakeClock(50.0)
    bus = MemoryBus(MemoryHub(), Keys("pace"), Member("world", "world"), clock=clock)
    server = WorldServer(
        find_world("box_pushing"), bus, time_scale=2.0, start_timeout=0.0, clock=clock
    )
    server.run(duration=1.0)
    assert server.world.sim_time == pytest.approx(1.0, abs=0.03)
    assert clock.now() - 50.0 == pytest.approx(0.5, abs=0.02)


def _lockstep_server(world: str = "box_pushing") -> tuple[WorldServer, MemoryBus, MemoryHub]:
    keys, hub = Keys(f"ls-{uuid.uuid4().hex[:6]}"), MemoryHub()
    bus = MemoryBus(hub, keys, Member("world", "world"))
    server = WorldServer(find_world(world), bus, time_scale=0.0, start_timeout=0.0)
    return server, bus, hub


def _frame_to(server: WorldServer, robot: str, t: float) -> SensorFrame:
    """The world makes and sends ``robot``'s frame at sim time ``t`` (as a step would)."""
    server.world.sim_time = t
    frame = server._lockstep_frame(server.world.frame(robot))
    server._send(frame)
    return frame


def _answer(server: WorldServer, frame: SensorFrame, *outbox: Activity | MissionEvent) -> None:
    cmd = ActuatorCommand(robot=frame.robot, seq=frame.seq, sim_time=frame.sim_time, outbox=outbox)
    server._on_cmd(server.bus.keys.cmd(frame.robot), cmd, frame.robot)


def test_in_lockstep_only_the_answer_to_the_latest_frame_moves_the_wheels() -> None:
    """An agent's own wheel stop (no answer to a frame) moves nothing; an answer to an older
    frame (flushed at a thaw) or one given twice is ignored; a thaw of a robot the world
    never counted as stopped changes nothing."""
    server, bus, _hub = _lockstep_server()
    keys = bus.keys
    body = server.world.robots["r2-left"]
    old = _frame_to(server, "r2-left", 0.1)
    latest = _frame_to(server, "r2-left", 0.2)
    go = ActuatorCommand(robot="r2-left", seq=latest.seq, left=0.2)
    server._on_cmd(keys.cmd("r2-left"), go, "x")
    server._on_cmd(keys.cmd("r2-left"), ActuatorCommand(robot="r2-left", seq=-1), "x")
    assert body.left == 0.2  # the stop was ignored
    assert bus.counters["lockstep_stops_ignored"] == 1
    server._on_cmd(keys.cmd("r2-left"), ActuatorCommand(robot="r2-left", seq=old.seq), "x")
    server._on_cmd(keys.cmd("r2-left"), ActuatorCommand(robot="r2-left", seq=latest.seq), "x")
    assert body.left == 0.2
    assert bus.counters["lockstep_stale_answers_ignored"] == 2
    server._on_control(keys.world_control, WorldControl(back=("r2-left",)), "launcher")
    assert "r2-left" not in server._joining  # never stopped: nothing to join


def test_the_world_is_the_radio_a_frozen_robot_hears_at_its_thaw_a_new_start_afresh() -> None:
    """What a robot broadcasts in its answer reaches its teammates in their next frames
    (not in a frame of the same step); what is broadcast while a robot is frozen waits in
    the world and comes in its join frame after the thaw; a new start of an agent hears
    nothing sent before it."""
    server, bus, _hub = _lockstep_server()
    ctl = bus.keys.world_control
    claim = Activity(robot="r2-left", task="push-left", behavior_set="push-left", sim_time=0.1)
    _answer(server, _frame_to(server, "r2-left", 0.1), claim)
    assert _frame_to(server, "r2-right", 0.2).inbox == (claim,)
    assert _frame_to(server, "r2-right", 0.3).inbox == ()  # delivered once

    server._on_control(ctl, WorldControl(gone=("r2-right",)), "launcher")  # frozen
    later = msgspec.structs.replace(claim, sim_time=0.4, seq=2)
    _answer(server, _frame_to(server, "r2-left", 0.4), later)
    assert server.radio.waiting("r2-right") == 1
    server.start_timeout = 0.3  # (no agent answers here: the join is given up after it)
    server._on_control(ctl, WorldControl(back=("r2-right",)), "launcher")  # thawed
    assert "r2-right" in server._joining
    server.world.sim_time = 0.5
    assert server._wait_for_joining() == ["r2-right"]
    assert server._sent["r2-right"][0].inbox == (later,)

    server._on_control(ctl, WorldControl(gone=("r2-right",)), "launcher")  # killed
    _answer(server, _frame_to(server, "r2-left", 0.6), msgspec.structs.replace(claim, seq=3))
    server._on_control(ctl, WorldControl(started=("r2-right",)), "launcher")
    assert server.radio.waiting("r2-right") == 0  # a new process: nothing from before


def test_a_broadcast_in_another_robots_name_is_refused() -> None:
    server, bus, _hub = _lockstep_server()
    forged = Activity(robot="r2-right", task="push-right", behavior_set="push-right")
    _answer(server, _frame_to(server, "r2-left", 0.1), forged)
    assert bus.counters["radio_spoofed"] == 1
    assert server.radio.waiting("r2-right") == 0


def test_the_world_judges_the_events_of_a_step_at_the_next_in_the_order_sent() -> None:
    """A world with a report objective takes the robots' mission events from their answers,
    and judges those of a step at the next one in the order they were sent, not as the
    answers came in. Two robots in the report area report: the one that reported first is
    credited, whichever answer the world had first."""
    server, _bus, _hub = _lockstep_server("patrol")
    assert server.hears_events
    for rid in ("r0", "r1"):
        server.world.robots[rid].body.position = (3.0, 3.4)  # in the report area
    f0 = _frame_to(server, "r0", 0.3)
    f1 = _frame_to(server, "r1", 0.5)
    _answer(server, f1, MissionEvent(robot="r1", kind="report", seq=1, sim_time=0.5))
    _answer(server, f0, MissionEvent(robot="r0", kind="report", seq=1, sim_time=0.3))
    report = server.world.parts[0]
    assert isinstance(report, objectives._Report) and report.spec.name == "report"
    assert report.reported is None  # judged at the next step, not when heard
    server._apply_events()
    assert report.reported == (0.3, "r0")


def test_the_barrier_waits_for_every_live_robots_answer_and_sends_a_frame_again() -> None:
    """A live robot that has not answered its latest frame holds the step; after
    ``resend_after`` the frame goes again unchanged; the answer opens the barrier."""
    server, bus, hub = _lockstep_server()
    keys = bus.keys
    agents = {r: MemoryBus(hub, keys, Member("agent", r)) for r in ("r2-left", "r2-right")}
    frames: dict[str, list[SensorFrame]] = {"r2-left": [], "r2-right": []}
    for rid, a in agents.items():
        a.declare_alive()
        a.subscribe(keys.sense(rid), SensorFrame, lambda _k, f, _s: frames[f.robot].append(f))
    bus.dispatch(0.0)
    for rid in agents:
        _answer(server, _frame_to(server, rid, 0.1))
    assert server.live() == ["r2-left", "r2-right"]
    for rid in agents:
        _frame_to(server, rid, 0.2)
    assert server._unanswered(server.live()) == ["r2-left", "r2-right"]
    server.resend_after = 0.0
    server._send_again(["r2-right"])
    for a in agents.values():
        a.dispatch(0.0)
    assert frames["r2-right"][-1] == frames["r2-right"][-2]  # the same frame, again
    for rid in agents:
        _answer(server, frames[rid][-1])
    assert server._unanswered(server.live()) == []


def test_a_dispatcher_takes_part_in_lockstep_as_a_bodiless_member_of_the_radio() -> None:
    """The central allocator's dispatcher: its frame brings the robots' allocation
    messages (not their activity), its answer's orders reach every robot in their next
    frames, and the barrier waits for it as for a robot."""
    from alliance_net.core.central import DISPATCHER
    from alliance_net.messages import Allocation

    keys, hub = Keys(f"ls-{uuid.uuid4().hex[:6]}"), MemoryHub()
    bus = MemoryBus(hub, keys, Member("world", "world"))
    server = WorldServer(
        find_world("box_pushing"), bus, time_scale=0.0, start_timeout=0.0, dispatcher=True
    )
    assert server.listeners == (DISPATCHER,)
    MemoryBus(hub, keys, Member("dispatcher", DISPATCHER)).declare_alive()
    for rid in ("r2-left", "r2-right"):
        MemoryBus(hub, keys, Member("agent", rid)).declare_alive()
    bus.dispatch(0.0)
    f = _frame_to(server, "r2-left", 0.1)
    state = Allocation(robot="r2-left", kind="state", seq=1, sim_time=0.1, costs={"push-left": 3.0})
    seen = Activity(
        robot="r2-left", task="push-left", behavior_set="push-left", seq=2, sim_time=0.1
    )
    _answer(server, f, state, seen)  # type: ignore[arg-type]
    mine = server._listener_frame(DISPATCHER)
    assert [type(m).__name__ for m in mine.inbox] == ["Allocation"]  # its radio: allocation only
    server._send(mine)
    order = Allocation(
        robot=DISPATCHER, kind="order", seq=1, sim_time=0.1, task="push-left", to="r2-left"
    )
    assert DISPATCHER in server._unanswered([DISPATCHER])  # the barrier waits for it
    cmd = ActuatorCommand(robot=DISPATCHER, seq=mine.seq, sim_time=0.1, outbox=(order,))
    server._on_cmd(keys.cmd(DISPATCHER), cmd, DISPATCHER)
    assert server._unanswered([DISPATCHER]) == []
    for rid in ("r2-left", "r2-right"):
        nxt = _frame_to(server, rid, 0.2)
        assert order in nxt.inbox, rid
