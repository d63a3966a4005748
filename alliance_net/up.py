"""``alliance up``: a whole fleet on this machine, from one command, to a report.

Starts the recorder, one agent per robot of the mission, then the world server, each a
fresh OS process connected to this launcher's Zenoh endpoint; waits until all are
alive; shows progress once a second; optionally kills and restarts agents at given sim
times (the simplest faults; the chaos controller does the rest); stops when the mission
completes, at the duration, or on Ctrl-C / SIGTERM; always stops every child; prints and
writes a summary. Exit status 0 exactly when the mission completed.

This is the application layer: it composes the packages (the mission comes from
``robot_agent``) without any of them depending on another.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType

from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig, free_tcp_endpoint
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.keys import Keys
from alliance_net.launcher import Fleet, wait_until
from alliance_net.messages import (
    Activity,
    Clock,
    WorldControl,
    WorldEvent,
    WorldFault,
    WorldHeal,
    WorldTruth,
)
from alliance_net.report_text import summarize
from alliance_net.stopflag import StopFlag


@dataclass
class Plan:
    mission: str
    fleet: str | None = None
    time_scale: float = 1.0
    seed: int | None = None
    duration: float | None = None
    out: Path | None = None
    knowledge: Path = Path("knowledge")
    kill: list[tuple[str, float]] = field(default_factory=list)
    seize: list[tuple[str, float]] = field(default_factory=list)
    """Kill the agent and take its body out of the arena (the paper's "seizing")."""
    restart: list[tuple[str, float]] = field(default_factory=list)
    start_timeout: float = 60.0


def parse_at(values: list[str], option: str) -> list[tuple[str, float]]:
    """``ROBOT@SIM_SECONDS`` items."""
    out = []
    for v in values:
        robot, sep, when = v.rpartition("@")
        try:
            if not sep or not robot:
                raise ValueError
            out.append((robot, float(when)))
        except ValueError:
            raise ValueError(
                f"{option} {v!r}: expected ROBOT@SIM_SECONDS, such as r2-right@40"
            ) from None
    return out


def run(plan: Plan, echo: Callable[[str], None] = print) -> int:
    from robot_agent.mission import load_mission

    mission = load_mission(plan.mission)
    name = plan.fleet or f"{mission.spec.name}-{os.getpid()}"
    out = plan.out or Path("runs") / name
    out.mkdir(parents=True, exist_ok=True)
    for robot, _ in plan.kill + plan.seize + plan.restart:
        if robot not in mission.robots:
            raise ValueError(
                f"no robot {robot!r} in mission {mission.spec.name} ({mission.robots})"
            )
    endpoint = free_tcp_endpoint()
    keys = Keys(name)
    bus = ZenohBus(keys, Member("launcher", "launcher"), BusConfig(listen=(endpoint,)))
    fleet = Fleet(name, out, [endpoint])
    stop = StopFlag()
    stopped_by = ""

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        nonlocal stopped_by
        stopped_by = signal.Signals(signum).name
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    state = _Watch()
    bus.subscribe(keys.world_truth, WorldTruth, lambda _k, t, _s: state.on_truth(t))
    bus.subscribe(keys.clock, Clock, lambda _k, c, _s: state.on_clock(c))
    bus.subscribe(keys.key("robot/*/activity"), Activity, lambda _k, a, _s: state.on_activity(a))
    bus.subscribe(keys.world_events, WorldEvent, lambda _k, e, _s: state.events.append(e))
    bus.watch_members()
    faults: list[dict[str, object]] = []
    common = ["--fleet", name, "--connect", endpoint]
    agent_argv = {
        r: fleet.alliance_argv(
            "agent", plan.mission, "--robot", r, *common, "--knowledge", str(plan.knowledge)
        )
        for r in mission.robots
    }
    completed = False
    try:
        echo(f"fleet {name}: mission {mission.spec.name}, record in {out}")
        try:
            fleet.start(
                "recorder", "recorder", fleet.alliance_argv("record", *common, "--out", str(out))
            )
            _wait_alive(bus, fleet, [("recorder", "recorder")], plan.start_timeout, stop)
            for r in mission.starting_robots:
                fleet.start("agent", r, agent_argv[r])
            agents = [("agent", r) for r in mission.starting_robots]
            _wait_alive(bus, fleet, agents, plan.start_timeout, stop)
            world_argv = [
                "world",
                mission.spec.world,
                *common,
                "--time-scale",
                str(plan.time_scale),
            ]
            if plan.seed is not None:
                world_argv += ["--seed", str(plan.seed)]
            fleet.start("world", "world", fleet.alliance_argv(*world_argv))
            _wait_alive(bus, fleet, [("world", "world")], plan.start_timeout, stop)
        except _Stopped:
            pass
        if not stop.is_set():
            echo(f"all {2 + len(mission.starting_robots)} processes alive; running")
            fleet.write_meta({"state": "running", "mission": mission.spec.name})
        pending = sorted(
            [(t, "kill", r) for r, t in plan.kill]
            + [(t, "seize", r) for r, t in plan.seize]
            + [(t, "restart", r) for r, t in plan.restart]
        )
        last_status = 0.0
        while not stop.is_set():
            bus.dispatch(0.1)
            while pending and state.sim_time >= pending[0][0]:
                _t, what, robot = pending.pop(0)
                if what in ("kill", "seize"):
                    fleet.signal("agent", robot, signal.SIGKILL)
                    if what == "seize":
                        fault = WorldFault(id=f"seize-{robot}", kind="remove_body", robot=robot)
                        bus.publish(keys.chaos_world, fault)
                        at = f"[sim {state.sim_time:7.2f} s]"
                        echo(f"{at} fault: {robot} seized (killed, body removed)")
                    else:
                        echo(f"[sim {state.sim_time:7.2f} s] fault: agent {robot} killed (SIGKILL)")
                else:
                    # pause the world while the agent boots, so it misses no sim time
                    bus.publish(keys.world_control, WorldControl(paused=True))
                    if any(r == robot for r, _ in plan.seize):  # its body comes back too
                        bus.publish(keys.chaos_world, WorldHeal(ids=(f"seize-{robot}",)))
                    fleet.start("agent", robot, agent_argv[robot])
                    try:
                        _wait_alive(bus, fleet, [("agent", robot)], plan.start_timeout, stop)
                    finally:
                        bus.publish(keys.world_control, WorldControl(paused=False))
                    echo(f"[sim {state.sim_time:7.2f} s] agent {robot} restarted")
                faults.append(
                    {"sim_time": state.sim_time, "wall": time.time(), "kind": what, "robot": robot}
                )
                fleet.write_meta({"faults": faults})
            if time.monotonic() - last_status >= 1.0:
                last_status = time.monotonic()
                echo(state.status())
            if state.complete:
                completed = True
                echo(f"[sim {state.sim_time:7.2f} s] mission complete")
                break
            if plan.duration is not None and state.sim_time >= plan.duration:
                echo(f"[sim {state.sim_time:7.2f} s] duration reached; mission not complete")
                break
            dead = [c for c in fleet.children if c.role in ("world", "recorder") and not c.alive()]
            if dead:
                echo(f"{dead[0].role} exited with code {dead[0].proc.returncode}; stopping")
                break
        if stop.is_set():
            echo(f"stopping on {stopped_by}")
    finally:
        fleet.stop_all()
        bus.close()
        for s, h in old.items():
            signal.signal(s, h)
        fleet.write_meta({"faults": faults, "completed": completed, "mission": mission.spec.name})
    text = summarize(out, faults)
    (out / "summary.txt").write_text(text)
    echo(text)
    return 0 if completed else 1


def _wait_alive(
    bus: ZenohBus,
    fleet: Fleet,
    members: list[tuple[str, str]],
    timeout: float,
    stop: StopFlag,
) -> None:
    def ready() -> bool:
        if stop.is_set():
            raise _Stopped
        for role, member in members:
            c = fleet.child(role, member)
            if c is not None and not c.alive():
                raise RuntimeError(
                    f"{role} {member} exited with code {c.proc.returncode} (see {fleet.out}/logs)"
                )
        return all(m in bus.members() for m in members)

    if not wait_until(ready, timeout, bus.dispatch):
        missing = [m for m in members if m not in bus.members()]
        raise RuntimeError(f"not alive after {timeout} s: {missing} (see {fleet.out}/logs)")


class _Stopped(Exception):
    """A stop signal arrived while the fleet was starting."""


class _Watch:
    def __init__(self) -> None:
        self.sim_time = 0.0
        self.truth: WorldTruth | None = None
        self.active: dict[str, tuple[str, float]] = {}
        self.events: list[WorldEvent] = []

    @property
    def complete(self) -> bool:
        return self.truth is not None and self.truth.complete

    def on_truth(self, t: WorldTruth) -> None:
        self.truth = t
        self.sim_time = max(self.sim_time, t.sim_time)

    def on_clock(self, c: Clock) -> None:
        self.sim_time = max(self.sim_time, c.sim_time)

    def on_activity(self, a: Activity) -> None:
        self.active[a.robot] = (a.task, a.sim_time)

    def status(self) -> str:
        robots = []
        for r, (task, at) in sorted(self.active.items()):
            robots.append(f"{r}: {task if self.sim_time - at < 1.0 else 'idle'}")
        progress = ""
        if self.truth is not None:
            items = [
                f"{k} {v:.2f}"
                for k, v in sorted(self.truth.progress.items())
                if k.endswith(("displacement", "heading_error", "progress"))
            ]
            progress = ", ".join(items)
        return (
            f"[sim {self.sim_time:7.2f} s] "
            + " | ".join(robots or ["(no activity yet)"])
            + (f" | {progress}" if progress else "")
        )
