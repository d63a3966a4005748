"""A whole team in one process, for a mission's tests: the world and every agent on an
in-memory bus, stepped together.

:class:`Team` runs the same :class:`~world_server.world.World` (physics, sensors, the
mission's objectives) and :class:`~robot_agent.agent.Agent` classes as a fleet, with the
bus's fault layer, but none of the timing of separate processes: a run of a minute of sim
time takes seconds, and the same seed gives the same run. It is no stand-in for the fleet
tests, which start real processes over Zenoh. One robot on scripted frames, with no world,
is :class:`robot_agent.testing.Robot`.

Example::

    from alliance_app.testing import Team

    def test_the_team_completes_the_mission() -> None:
        team = Team("toy_goal", seed=1)
        run = team.run(until=60.0)
        assert run.complete_at is not None and run.complete_at < 40.0
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

from alliance_net.bus.base import Member
from alliance_net.bus.memory import MemoryBus, MemoryHub
from alliance_net.core.trace import TickTrace
from alliance_net.keys import Keys
from alliance_net.messages import (
    MAX_DIRECTIVE_LIFETIME,
    Activity,
    ActuatorCommand,
    FaultDirective,
    HealDirective,
    MissionEvent,
    MotivationTrace,
    Scope,
    WorldTruth,
)
from alliance_net.worlds.spec import find_world
from robot_agent.agent import Agent
from robot_agent.mission import load_mission
from world_server.world import World


@dataclass
class TeamRun:
    """What one in-process run did."""

    complete_at: float | None = None
    end_time: float = 0.0
    activations: list[tuple[float, str, str]] = field(default_factory=list)
    """(sim time, robot, behavior set) of every activation."""
    traces: dict[str, list[TickTrace]] = field(default_factory=dict)
    """Every decision tick of every robot, as published."""
    broadcasts: list[tuple[float, str, str, str]] = field(default_factory=list)
    """(sim time, robot, task, behavior set) of every activity broadcast."""
    events: list[MissionEvent] = field(default_factory=list)
    """Every mission event, once (a copy sent again is left out)."""
    truth: WorldTruth | None = None
    """The world's ground truth at the end."""


class Team:
    """The world and every robot of a mission (its starting ones) in one process."""

    def __init__(
        self,
        mission: str = "",
        seed: int = 1,
        knowledge_dir: Path | None = None,
        world: str | None = None,
    ) -> None:
        from alliance_net.missions import default_package

        self.knowledge_dir = knowledge_dir
        """Where each agent keeps its knowledge and memory (None: nowhere)."""
        self.mission = load_mission(mission or default_package().name, world)
        self.seed = seed
        self.hub = MemoryHub()
        self.keys = Keys(f"inproc-{seed}")
        self.world = World(find_world(self.mission.spec.world), seed)
        self.wbus = MemoryBus(self.hub, self.keys, Member("world", "world"))
        self.wbus.subscribe(self.keys.key("robot/*/cmd"), ActuatorCommand, self._on_cmd)
        self.run_info = TeamRun()
        self._events_seen: set[tuple[str, int, float]] = set()
        self.wbus.subscribe(self.keys.key("robot/*/event"), MissionEvent, self._on_event)
        self.wbus.subscribe(self.keys.key("robot/*/trace"), MotivationTrace, self._on_trace)
        self.wbus.subscribe(self.keys.key("robot/*/activity"), Activity, self._on_activity)
        self.agents: dict[str, Agent] = {}
        self.frozen: set[str] = set()
        self._in_force: dict[str, FaultDirective] = {}
        self._renewed = time.monotonic()
        for rid in list(self.world.robots):
            self.start_agent(rid)

    def _on_cmd(self, _key: str, cmd: ActuatorCommand, _sender: str) -> None:
        self.world.command(cmd)

    def _on_event(self, _key: str, m: MissionEvent, _sender: str) -> None:
        self.world.hear_event(m.robot, m.kind, m.sim_time)  # the world's referee
        ident = (m.robot, m.seq, m.sim_time)
        if ident not in self._events_seen:
            self._events_seen.add(ident)
            self.run_info.events.append(m)
            self.on_event(m)

    def on_event(self, m: MissionEvent) -> None:
        """Each mission event once, as it comes (for a subclass to follow)."""

    def on_step(self, truth: WorldTruth) -> None:
        """The world's truth after each step that sent frames (for a subclass)."""

    def _on_trace(self, _key: str, m: MotivationTrace, _sender: str) -> None:
        self.run_info.traces.setdefault(m.robot, []).append(m.trace)

    def _on_activity(self, _key: str, m: Activity, _sender: str) -> None:
        self.run_info.broadcasts.append((m.sim_time, m.robot, m.task, m.behavior_set))

    # -- faults ----------------------------------------------------------------------------

    def start_agent(self, robot: str) -> Agent:
        """Start (or start again) the robot's agent."""
        bus = MemoryBus(self.hub, self.keys, Member("agent", robot))
        agent = Agent(self.mission, robot, bus, self.knowledge_dir, seed=self.seed)
        self.agents[robot] = agent
        return agent

    def kill(self, robot: str, remove_body: bool = False) -> None:
        """End the robot's agent (and take its body out of the arena: a seize)."""
        agent = self.agents.pop(robot)
        self.frozen.discard(robot)
        agent.bus.close()
        if remove_body:
            self.world.remove_robot(robot)

    def drop(self, keys: str, probability: float, seed: int, fault_id: str = "drop") -> None:
        """Lose each message on ``keys`` (a relative key pattern) with ``probability``."""
        d = FaultDirective(
            id=fault_id,
            kind="drop",
            scope=Scope(keys=keys),
            probability=probability,
            seed=seed,
            lifetime=MAX_DIRECTIVE_LIFETIME,
        )
        self._impose(d)

    def partition(self, *groups: tuple[str, ...], fault_id: str = "split") -> None:
        """Split the team into groups that do not hear each other."""
        d = FaultDirective(
            id=fault_id, kind="partition", groups=groups, lifetime=MAX_DIRECTIVE_LIFETIME
        )
        self._impose(d)

    def _impose(self, d: FaultDirective) -> None:
        """Send a directive and keep it in force (renewed, as the chaos controller does)."""
        self._in_force[d.id] = d
        self.wbus.publish(self.keys.chaos, d)
        self._pump()

    def _renew(self) -> None:
        if self._in_force and time.monotonic() - self._renewed >= 5.0:
            self._renewed = time.monotonic()
            for d in self._in_force.values():
                self.wbus.publish(self.keys.chaos, d)

    def heal(self, *ids: str) -> None:
        """End the named transport faults."""
        for i in ids:
            self._in_force.pop(i, None)
        self.wbus.publish(self.keys.chaos, HealDirective(ids=ids))
        self._pump()

    def freeze(self, robot: str) -> None:
        """Stop running the agent (as SIGSTOP does); what reaches it waits in its queue."""
        if robot in self.agents:
            self.frozen.add(robot)

    def thaw(self, robot: str) -> None:
        self.frozen.discard(robot)

    # -- the run ---------------------------------------------------------------------------

    def _pump(self) -> None:
        for _ in range(3):
            for rid, a in list(self.agents.items()):
                if rid not in self.frozen:
                    a.bus.dispatch(0.0)
            self.wbus.dispatch(0.0)

    def run(
        self,
        until: float,
        *,
        at: dict[float, Callable[[Self], None]] | None = None,
        stop_on_complete: bool = True,
    ) -> TeamRun:
        """Step the world and the agents until sim time ``until`` (or the mission's
        completion), calling each of ``at``'s functions once its sim time has come."""
        w = self.world
        pending = sorted((at or {}).items())
        info = self.run_info
        last_active: dict[str, str | None] = {}
        while w.sim_time < until:
            while pending and w.sim_time >= pending[0][0]:
                pending.pop(0)[1](self)
            w.step()
            frames = w.frames_due()
            if not frames:
                continue
            self._renew()
            for frame in frames:
                self.wbus.publish(self.keys.sense(frame.robot), frame)
            self._pump()
            for rid, a in self.agents.items():
                active = a.core.active
                if active is not None and active != last_active.get(rid):
                    info.activations.append((w.sim_time, rid, active))
                last_active[rid] = active
            truth = info.truth = w.truth()
            self.on_step(truth)
            if truth.complete and info.complete_at is None:
                info.complete_at = w.sim_time
                if stop_on_complete:
                    break
        info.end_time = w.sim_time
        return info
