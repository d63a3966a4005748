"""The process faults of a fleet whose processes can be started: ``kill``, ``seize``,
``restart``, ``add``, ``replace`` and signals, as one mixin.

:class:`alliance_app.up.FleetRun` (a fleet this process launched, on this machine or
through the host daemons of a deployment) and
:class:`alliance_app.attach.AttachedDeployment` (a deployed fleet a controller joined)
both carry them out with it, on their ``fleet`` (a
:class:`alliance_net.launcher.Processes` or :class:`alliance_app.deployed.DeployedProcesses`).
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable
from typing import Any, Protocol

from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.core.central import DISPATCHER
from alliance_net.keys import Keys
from alliance_net.messages import WorldControl, WorldFault, WorldHeal
from alliance_net.mission import Mission
from alliance_net.watch import FleetWatch


class _Processes(Protocol):
    def start(self, role: str, member: str, argv: list[str]) -> Any: ...
    def child(self, role: str, member: str) -> Any: ...
    def signal(self, role: str, member: str, sig: int) -> bool: ...
    def write_meta(self, extra: dict[str, Any] | None = None) -> None: ...


class ProcessFaults:
    """Needs: ``fleet``, ``bus``, ``keys``, ``state``, ``mission``, ``echo``, ``faults``,
    ``extra_meta``, ``world_expected``, ``agent_argv`` (robot → its agent's arguments),
    ``_seized``, ``_on_purpose`` and ``wait_alive(members)``."""

    fleet: _Processes
    bus: ZenohBus
    keys: Keys
    state: FleetWatch
    mission: Mission
    echo: Callable[[str], None]
    faults: list[dict[str, Any]]
    extra_meta: dict[str, Any]
    world_expected: list[tuple[str, str]]
    agent_argv: dict[str, list[str]]
    _seized: set[str]
    _on_purpose: set[int]
    """The process ids of agents a fault ended (or told to end): any other agent that ends
    has crashed."""

    @property
    def sim_time(self) -> float:
        return self.state.sim_time

    def at(self) -> str:
        return self.state.at()

    def wait_alive(self, members: list[tuple[str, str]]) -> None:
        raise NotImplementedError

    def check_robot(self, robot: str) -> None:
        if robot not in self.mission.robots:
            raise ValueError(
                f"no robot {robot!r} in mission {self.mission.spec.name} ({self.mission.robots})"
            )

    def record_fault(self, kind: str, **detail: object) -> None:
        self.faults.append({"sim_time": self.sim_time, "wall": time.time(), "kind": kind, **detail})
        self.fleet.write_meta({"faults": self.faults, **self.extra_meta})

    def _control(self, **what: tuple[str, ...]) -> None:
        """Tell the world which agents were stopped (``gone``), thawed (``back``) or started
        (``started``) on purpose, so that the lockstep barrier stops or starts waiting for
        them at this very step."""
        control = WorldControl(**what)  # type: ignore[arg-type]
        self.bus.publish(self.keys.world_control, control)
        self.state.on_control(control)  # (at once: the token's end may come before the echo)

    def _world(self, directive: WorldFault | WorldHeal, event: str) -> None:
        """Send a world directive; the controller waits for the world's word on it before
        time goes on (``world_expected``)."""
        self.bus.publish(self.keys.chaos_world, directive)
        ids = (directive.id,) if isinstance(directive, WorldFault) else directive.ids
        self.world_expected.extend((i, event) for i in ids)

    @staticmethod
    def role_of(member: str) -> str:
        """The role of a process fault's target: a robot's agent, or the dispatcher."""
        return DISPATCHER if member == DISPATCHER else "agent"

    def _ending(self, robot: str) -> None:
        """The robot's agent is about to be ended by a fault: its end is no crash."""
        c = self.fleet.child(self.role_of(robot), robot)
        if c is not None:
            self._on_purpose.add(c.pid)

    def _running(self, robot: str) -> bool:
        c = self.fleet.child(self.role_of(robot), robot)
        return c is not None and c.alive()

    def _end_running(self, robot: str) -> bool:
        """Kill the robot's agent if one runs (a frozen one too); whether one did."""
        if not self._running(robot):
            return False
        self._ending(robot)
        self.fleet.signal(self.role_of(robot), robot, signal.SIGCONT)
        self.fleet.signal(self.role_of(robot), robot, signal.SIGKILL)
        return True

    def _boot(self, robot: str) -> None:
        """Start the robot's agent while the world is paused, wait until it is on the bus,
        then let the world run on."""
        role = self.role_of(robot)
        self.fleet.start(role, robot, self.agent_argv[robot])
        try:
            self.wait_alive([(role, robot)])
            self._control(started=(robot,))
        finally:
            self.bus.publish(self.keys.world_control, WorldControl(paused=False))

    def kill(self, robot: str) -> None:
        self._ending(robot)
        self.fleet.signal(self.role_of(robot), robot, signal.SIGKILL)
        self._control(gone=(robot,))
        self.echo(f"{self.at()} fault: agent {robot} killed (SIGKILL)")
        self.record_fault("kill", robot=robot)

    def seize(self, robot: str) -> None:
        self._ending(robot)
        self.fleet.signal("agent", robot, signal.SIGKILL)
        self._control(gone=(robot,))
        self._world(WorldFault(id=f"seize-{robot}", kind="remove_body", robot=robot), "applied")
        self._seized.add(robot)
        self.echo(f"{self.at()} fault: {robot} seized (killed, body removed)")
        self.record_fault("seize", robot=robot)

    def restart(self, robot: str) -> None:
        # pause the world while the agent boots, so it misses no sim time
        self.bus.publish(self.keys.world_control, WorldControl(paused=True))
        if self._end_running(robot):  # never two agents for one body
            self._control(gone=(robot,))
            self.echo(f"{self.at()} restart of {robot}, whose agent still ran: killed it first")
            self.record_fault("kill", robot=robot, reason="restart of a running agent")
        if robot in self._seized:  # its body comes back too
            self._world(WorldHeal(ids=(f"seize-{robot}",)), "healed")
            self._seized.discard(robot)
        self._boot(robot)
        self.echo(f"{self.at()} agent {robot} restarted")
        self.record_fault("restart", robot=robot)

    def add(self, robot: str) -> None:
        """Put the spare ``robot`` into the arena where the world file places it and start
        its agent (a new member joining the running team)."""
        self.check_robot(robot)
        self.bus.publish(self.keys.world_control, WorldControl(paused=True))
        if self._end_running(robot):  # never two agents for one body
            self.echo(f"{self.at()} add of {robot}, whose agent still ran: killed it first")
        self._world(WorldFault(id=f"add-{robot}", kind="add_body", robot=robot), "applied")
        self._boot(robot)
        self.echo(f"{self.at()} fault: {robot} added (a new member joins)")
        self.record_fault("add", robot=robot)

    def replace(self, old: str, new: str) -> None:
        """Take robot ``old`` out (process killed, body removed) and put robot ``new`` (a
        spare of the world, perhaps of another type) where ``old`` stood, with its agent."""
        self.check_robot(new)
        # pause first: the world would otherwise run on while the launcher works
        self.bus.publish(self.keys.world_control, WorldControl(paused=True))
        pose = self.state.bodies.get(old)
        self._ending(old)
        self.fleet.signal("agent", old, signal.SIGCONT)  # a frozen one dies as well
        self.fleet.signal("agent", old, signal.SIGKILL)
        self._control(gone=(old,))
        if self._end_running(new):  # the spare's agent must not run twice
            self.echo(f"{self.at()} replace by {new}, whose agent still ran: killed it first")
        self._world(WorldFault(id=f"seize-{old}", kind="remove_body", robot=old), "applied")
        self._seized.add(old)
        add = WorldFault(
            id=f"add-{new}",
            kind="add_body",
            robot=new,
            position=None if pose is None else (pose[0], pose[1]),
            heading=0.0 if pose is None else math.degrees(pose[2]),
        )
        self._world(add, "applied")
        self._boot(new)
        self.echo(f"{self.at()} fault: {old} replaced by {new}")
        self.record_fault("replace", robot=old, by=new)

    def signal(self, role: str, member: str, sig: signal.Signals) -> bool:
        if role == "agent":
            role = self.role_of(member)  # (the dispatcher is a fault's target as a robot is)
        if role in ("agent", DISPATCHER) and sig in (signal.SIGTERM, signal.SIGKILL, signal.SIGINT):
            self._ending(member)
        done = self.fleet.signal(role, member, sig)
        if done and role in ("agent", DISPATCHER):
            if sig in (signal.SIGSTOP, signal.SIGTERM, signal.SIGKILL):
                self._control(gone=(member,))
            elif sig == signal.SIGCONT:
                self._control(back=(member,))
        self.echo(
            f"{self.at()} fault: {sig.name} to {role} {member}" + ("" if done else " (not running)")
        )
        self.record_fault(sig.name.lower(), role=role, robot=member)
        return done
