"""The world server as a real process, driven by a client over Zenoh."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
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
    ActuatorCommand,
    BusStats,
    Clock,
    Heard,
    MissionEvent,
    SensorFrame,
    WorldControl,
    WorldEvent,
    WorldFault,
    WorldHeal,
    WorldTruth,
)
from alliance_net.recorder import Recorder
from alliance_net.testing.fake_clock import FakeClock
from alliance_net.waiting import wait_until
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


def test_lockstep_accounting_of_stops_thaws_and_restarts() -> None:
    """In lockstep: an agent's own wheel stop (no answer to a frame) moves nothing; a thaw
    of a robot the world never counted as stopped changes nothing; a robot started again
    joins once its teammates have seen its new agent on the bus."""
    keys, hub = Keys("acct"), MemoryHub()
    bus = MemoryBus(hub, keys, Member("world", "world"))
    server = WorldServer(find_world("box_pushing"), bus, time_scale=0.0, start_timeout=0.0)
    mate = MemoryBus(hub, keys, Member("agent", "r2-right"))
    mate.declare_alive()
    bus.dispatch(0.0)
    body = server.world.robots["r2-left"]
    server._on_cmd(keys.cmd("r2-left"), ActuatorCommand(robot="r2-left", seq=3, left=0.2), "x")
    server._on_cmd(keys.cmd("r2-left"), ActuatorCommand(robot="r2-left", seq=-1), "x")
    assert body.left == 0.2  # the stop was ignored
    assert bus.counters["lockstep_stops_ignored"] == 1

    server._on_control(keys.world_control, WorldControl(back=("r2-left",)), "launcher")
    assert "r2-left" not in server._joining  # never stopped: nothing to join

    server._on_heard(keys.heard("r2-right"), Heard(robot="r2-right", joins={"r2-left": 1}), "x")
    server._on_control(keys.world_control, WorldControl(gone=("r2-left",)), "launcher")
    server._on_control(keys.world_control, WorldControl(started=("r2-left",)), "launcher")
    assert "r2-left" in server._joining
    server._answered["r2-right"] = 0  # r2-right is live
    assert "r2-right" in server.live()
    assert not server._reachable("r2-left")  # r2-right has not seen the new agent yet
    server._on_heard(keys.heard("r2-right"), Heard(robot="r2-right", joins={"r2-left": 2}), "x")
    assert server._reachable("r2-left")


def test_a_thawed_robot_joins_once_every_teammate_has_seen_its_token_again() -> None:
    """box_storm, seed 5: r2-right frozen at 175.78 s, r2-left started again at 178 s,
    r2-right thawed at 180.78 s. A stopped process takes no part in Zenoh's handshake, so
    the two connect only after the thaw: time waits until r2-left has seen r2-right's
    token declared again (the thawed agent does that on its first frame)."""
    keys, hub = Keys("thaw"), MemoryHub()
    bus = MemoryBus(hub, keys, Member("world", "world"))
    server = WorldServer(find_world("box_pushing"), bus, time_scale=0.0, start_timeout=0.0)
    ctl = keys.world_control
    left = MemoryBus(hub, keys, Member("agent", "r2-left"))
    left.declare_alive()
    bus.dispatch(0.0)

    def heard(robot: str, boot: int, joins: dict[str, int]) -> None:
        server._on_heard(keys.heard(robot), Heard(robot=robot, boot=boot, joins=joins), "x")

    heard("r2-left", 1, {"r2-right": 1})
    heard("r2-right", 1, {"r2-left": 1})
    server._on_control(ctl, WorldControl(gone=("r2-right",)), "launcher")  # frozen
    server._on_control(ctl, WorldControl(gone=("r2-left",)), "launcher")  # killed
    server._on_control(ctl, WorldControl(started=("r2-left",)), "launcher")
    heard("r2-left", 2, {"r2-right": 1})  # the new process saw the stopped one's old token
    server._answered["r2-left"] = 0
    server._joining.pop("r2-left")  # it joined while r2-right was stopped
    assert "r2-left" in server.live()
    server._on_control(ctl, WorldControl(back=("r2-right",)), "launcher")  # thawed
    assert "r2-right" in server._joining
    assert not server._reachable("r2-right")  # the old token proves nothing
    heard("r2-left", 2, {"r2-right": 2})  # it saw the token declared again
    assert server._reachable("r2-right")


def test_declaring_a_token_again_shows_a_leave_and_a_join() -> None:

    keys, hub = Keys("redeclare"), MemoryHub()
    a = MemoryBus(hub, keys, Member("agent", "a"))
    b = MemoryBus(hub, keys, Member("agent", "b"))
    seen: list[tuple[str, str]] = []
    b.watch_members(lambda _r, m: seen.append(("join", m)), lambda _r, m: seen.append(("leave", m)))
    a.declare_alive()
    b.dispatch(0.0)
    a.redeclare_alive()
    b.dispatch(0.0)
    assert seen == [("join", "a"), ("leave", "a"), ("join", "a")]


def test_a_robot_joins_once_the_recorder_has_seen_its_agent_come_on_again(
    tmp_path: Path,
) -> None:
    """box_storm, seed 5: r2-right thawed at 180.78 s after a stop longer than the lease
    was not linked to the recorder again until later, and in some runs none of its traces
    up to its kill at 190 s were recorded. The recorder says at once when an agent comes
    onto the bus (BusStats.tokens), and a join ends only once it has seen the robot's
    agent come on since the robot went."""
    keys, hub = Keys("rec-join"), MemoryHub()
    bus = MemoryBus(hub, keys, Member("world", "world"))
    server = WorldServer(find_world("box_pushing"), bus, time_scale=0.0, start_timeout=0.0)
    ctl = keys.world_control
    assert server._recorder_sees("r2-right")  # a fleet with no recorder: nothing to wait for
    recorder = Recorder(MemoryBus(hub, keys, Member("recorder", "recorder")), tmp_path)
    thread = threading.Thread(target=recorder.run, daemon=True)
    thread.start()
    try:
        right = MemoryBus(hub, keys, Member("agent", "r2-right"))
        right.declare_alive()

        def recorded(n: int) -> bool:
            bus.dispatch(0.0)
            return server._recorded.get("r2-right", 0) == n

        assert wait_until(lambda: recorded(1), 30.0)  # published at once, not in a while
        assert server._recorder_sees("r2-right")
        server._on_control(ctl, WorldControl(gone=("r2-right",)), "launcher")  # frozen
        server._on_control(ctl, WorldControl(back=("r2-right",)), "launcher")  # thawed
        assert "r2-right" in server._joining
        assert not server._recorder_sees("r2-right")  # the token of before proves nothing
        right.redeclare_alive()  # as the thawed agent does on its first frame
        assert wait_until(lambda: recorded(2), 30.0)
        assert server._recorder_sees("r2-right")
    finally:
        recorder.stop_event.set()
        thread.join(timeout=30)

    # a recorder started again counts from zero: what it has seen since counts
    server._on_control(ctl, WorldControl(gone=("r2-left",)), "launcher")
    stats = keys.stats("recorder", "recorder")
    again = BusStats(role="recorder", id="recorder", counters={"received": 3})
    server._on_recorder(stats, msgspec.structs.replace(again, tokens={"r2-right": 1}), "x")
    assert not server._recorder_sees("r2-left")
    server._on_recorder(stats, msgspec.structs.replace(again, tokens={"r2-left": 1}), "x")
    assert server._recorder_sees("r2-left")


def test_the_world_steps_only_once_it_has_heard_every_event_and_judges_them_in_order() -> None:
    """A world with a report objective listens to the robots' events like a teammate: the
    barrier stays shut until the world has heard every peer message a robot's answer counts
    (activity and events), and the events heard by a step are judged at the next one in
    the order they were sent, not as they came in. Two robots in the report area report at
    once: the one that reported first is credited, whichever the world heard first (before,
    an event heard a step late was judged where its robot stood a step later)."""
    keys, hub = Keys("ears"), MemoryHub()
    bus = MemoryBus(hub, keys, Member("world", "world"))
    server = WorldServer(find_world("patrol"), bus, time_scale=0.0, start_timeout=0.0)
    assert server.hears_events
    agents = {}
    for rid in ("r0", "r1", "r2"):
        agents[rid] = MemoryBus(hub, keys, Member("agent", rid))
        agents[rid].declare_alive()
        server.world.robots[rid].body.position = (3.0, 3.4)  # in the report area
    bus.dispatch(0.0)
    for rid in agents:
        server._last_frame[rid] = 0
        server._on_cmd(keys.cmd(rid), ActuatorCommand(robot=rid, seq=0), rid)
    assert server.live() == ["r0", "r1", "r2"] and server.barrier_open()

    # r0 reports at sim 0.3, r1 at sim 0.5; r1's report comes in first
    agents["r0"].advance_sim(0.3)
    agents["r1"].advance_sim(0.5)
    sent = {"r0": 1, "r1": 1, "r2": 0}
    for rid, n in sent.items():
        heard = {mate: m for mate, m in sent.items() if mate != rid}  # the teammates heard all
        answer = ActuatorCommand(robot=rid, seq=0, sent=n, heard=heard)
        server._on_cmd(keys.cmd(rid), answer, rid)
    assert not server.barrier_open()
    assert "the world to hear 1 from r0 (heard 0)" in server.barrier_waits()
    for rid, at in (("r1", 0.5), ("r0", 0.3)):
        m = MissionEvent(robot=rid, kind="report", seq=1, sim_time=at)
        agents[rid].publish(keys.event(rid), m)
        bus.dispatch(0.0)
        assert server.barrier_open() == (rid == "r0")
    assert not server.world._reported  # judged at the next step, not when heard
    server._apply_events()
    assert server.world._reported["report"] == (0.3, "r0")
