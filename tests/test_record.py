"""The record: appended as it arrives, readable after any crash, filterable."""

from __future__ import annotations

import signal
import subprocess
import sys
import uuid
from pathlib import Path

from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig, free_tcp_endpoint
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.codec import encode
from alliance_net.core.trace import EndReason, TickTrace
from alliance_net.keys import Keys
from alliance_net.messages import Activity, Clock, MissionEvent, MotivationTrace
from alliance_net.record import Record, RecordWriter, read_entries
from alliance_net.waiting import wait_until


def activity(seq: int, t: float = 1.0, robot: str = "r1") -> Activity:
    return Activity(robot=robot, task="push-left", behavior_set="push-left", seq=seq, sim_time=t)


def test_a_cut_off_tail_ends_the_record_cleanly(tmp_path: Path) -> None:
    keys = Keys("rec")
    w = RecordWriter(tmp_path)
    for i in range(10):
        w.append("msg", keys.activity("r1"), "r1", encode(activity(i)))
    w.close()
    path = tmp_path / "record.bin"
    data = path.read_bytes()
    for cut in (1, 3, 7):
        path.write_bytes(data[:-cut])
        entries = list(read_entries(tmp_path))
        assert len(entries) == 9
        got = [m.seq for _e, m in Record(tmp_path, "rec").decoded() if isinstance(m, Activity)]
        assert got == list(range(9))


def test_a_record_read_while_written_reads_on_and_rereads_a_tail_once_whole(
    tmp_path: Path,
) -> None:
    keys = Keys("rec")
    w = RecordWriter(tmp_path)
    for i in range(4):
        w.append("msg", keys.activity("r1"), "r1", encode(activity(i)))
    w.append("msg", keys.activity("r1"), "r1", b"\xc1garbage")
    w.flush()
    rec = Record(tmp_path, "rec")
    assert [m.seq for _e, m in rec.messages(Activity)] == [0, 1, 2, 3]  # type: ignore[attr-defined]
    assert rec.undecodable == 1
    path = tmp_path / "record.bin"
    whole = path.read_bytes()
    w.append("msg", keys.activity("r1"), "r1", encode(activity(4)))
    w.append("msg", keys.activity("r1"), "r1", encode(activity(5)))
    w.close()
    grown = path.read_bytes()
    path.write_bytes(grown[:-3])  # the last entry cut short, as if mid-write
    assert [m.seq for _e, m in rec.messages(Activity)] == [0, 1, 2, 3, 4]  # type: ignore[attr-defined]
    path.write_bytes(grown)
    assert [m.seq for _e, m in rec.messages(Activity)] == list(range(6))  # type: ignore[attr-defined]
    assert len(list(rec.entries())) == 7 and len(whole) < len(grown)
    assert rec.undecodable == 1  # counted once, however often the record is read


def test_copies_of_a_mission_event_are_read_back_once(tmp_path: Path) -> None:
    keys = Keys("rec")
    w = RecordWriter(tmp_path)
    first = MissionEvent(robot="r1", kind="pushed", seq=3, sim_time=4.0, data={"end": "left"})
    again = MissionEvent(robot="r1", kind="pushed", seq=4, sim_time=6.0, data={"end": "left"})
    for m in (first, first, again, first, again):  # copies, one arriving after the next event
        w.append("msg", keys.event("r1"), "r1", encode(m))
    w.close()
    got = [m for _e, m in Record(tmp_path, "rec").messages(MissionEvent)]
    assert got == [first, again]
    assert len(list(read_entries(tmp_path))) == 5  # the raw record keeps every copy


def test_a_recorder_killed_with_sigkill_leaves_a_record_that_reads_cleanly(tmp_path: Path) -> None:
    keys = Keys(f"rec-{uuid.uuid4().hex[:8]}")
    endpoint = free_tcp_endpoint()
    bus = ZenohBus(keys, Member("test", "pub"), BusConfig(listen=(endpoint,)))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "alliance_app",
            "record",
            "--out",
            str(tmp_path),
            "--fleet",
            keys.fleet,
            "--connect",
            endpoint,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        bus.watch_members()
        bus.declare_alive()
        assert wait_until(
            lambda: (bus.dispatch(0.02), ("recorder", "recorder") in bus.members())[1], 60.0
        )
        n = 3000
        for i in range(n):
            bus.publish(keys.activity("r1"), activity(i, t=i * 0.1))

        def recorded() -> int:
            if not (tmp_path / "record.bin").exists():
                return 0
            return sum(1 for e in read_entries(tmp_path) if e.kind == "msg")

        assert wait_until(lambda: recorded() >= n, 60.0)  # flushed to disk while running
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        bus.close()
    rec = Record(tmp_path, keys.fleet)
    seqs = [m.seq for _e, m in rec.messages(Activity) if isinstance(m, Activity)]
    assert seqs == list(range(n))
    assert rec.undecodable == 0
    joins = [(kind, role) for _t, kind, role, _m in rec.membership()]
    assert ("join", "test") in joins


def test_alliance_log_filters_by_key_robot_and_time(tmp_path: Path) -> None:
    keys = Keys("logged")
    w = RecordWriter(tmp_path)
    for i in range(20):
        robot = "r1" if i % 2 else "r2"
        w.append("msg", keys.activity(robot), robot, encode(activity(i, t=float(i), robot=robot)))
    w.append("msg", keys.clock, "world", encode(Clock(sim_time=5.0)))
    w.append("msg", keys.activity("r1"), "x", b"\xc1garbage")
    pushed = MissionEvent(robot="r1", kind="pushed", seq=3, sim_time=6.0, data={"end": "left"})
    for _copy in range(3):  # one event sent three times (event_copies)
        w.append("msg", keys.event("r1"), "r1", encode(pushed))
    w.append("leave", keys.alive("agent", "r2"), "r2", b"")
    w.close()
    (tmp_path / "fleet.json").write_text('{"fleet": "logged"}')

    def log(*args: str) -> list[str]:
        out = subprocess.run(
            [sys.executable, "-m", "alliance_app", "log", str(tmp_path), *args],
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
        )
        return out.stdout.strip().splitlines()

    assert len(log()) == 24  # the event once
    assert len(log("--raw")) == 26  # and its three copies
    # a leave has no sim time of its own: the line has the latest one before it
    assert log("--key", "alive/**")[0].split()[:3] == ["~", "19.00", "leave"]
    assert len(log("--key", "robot/*/event", "--raw")) == 3
    only_r1 = log("--robot", "r1", "--key", "robot/*/activity")
    assert len(only_r1) == 11 and all("robot/r1/activity" in line for line in only_r1)
    assert "undecodable" in only_r1[-1]
    window = log("--key", "robot/*/activity", "--since", "4", "--until", "7")
    assert [line.split()[0] for line in window] == ["4.00", "5.00", "6.00", "7.00"]
    assert len(log("--limit", "3")) == 3


def _tick(robot: str, now: float, active: str | None, **change: str | None) -> MotivationTrace:
    trace = TickTrace(
        robot=robot,
        now=now,
        dt=0.1,
        theta=10.0,
        active=active,
        active_task=active,
        activated=change.get("activated"),
        deactivated=change.get("deactivated"),
        end_reason=EndReason(change["reason"]) if change.get("reason") else None,
        sets=(),
    )
    return MotivationTrace(robot=robot, seq=int(now * 10), trace=trace)


def test_a_span_cut_short_by_a_kill_ends_where_its_agent_was_last_heard(tmp_path: Path) -> None:
    """An agent killed mid-activation sends no end of it; the next agent of that robot
    starts idle. The span ends at the dead agent's last tick, as ``stopped``, and is not
    lost, nor stretched over the outage."""
    keys = Keys("spans")
    w = RecordWriter(tmp_path)
    ticks = [
        _tick("r1", 1.0, "push-left", activated="push-left"),
        _tick("r1", 2.0, "push-left"),
        _tick("r1", 3.0, None, deactivated="push-left", reason="done"),
        _tick("r1", 4.0, "push-right", activated="push-right"),
        _tick("r1", 5.0, "push-right"),  # killed after this tick
        _tick("r1", 13.0, None),  # the new agent, idle
        _tick("r1", 14.0, "push-left", activated="push-left"),
        _tick("r1", 15.0, "push-left"),
    ]
    for m in ticks:
        w.append("msg", keys.trace("r1"), "r1", encode(m))
    w.close()
    spans = [(s.behavior_set, s.start, s.end, s.reason) for s in Record(tmp_path, "spans").spans()]
    assert spans == [
        ("push-left", 1.0, 3.0, "done"),
        ("push-right", 4.0, 5.0, "stopped"),
        ("push-left", 14.0, 15.0, "running"),
    ]
