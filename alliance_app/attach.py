"""Driving a fleet that is already running (started by ``alliance up``), from its fleet.json.

The controller joins the fleet's Zenoh network as a member of its own, acts on processes
by their process ids (so only on this machine), and on links and the world through the
fleet's chaos keys. It cannot start processes: ``restart`` and ``replace`` need the
launcher and are refused. The fleet's own recorder keeps the record the expectations are
checked against.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec

from alliance_app.deployed import DeployedProcesses, RemoteChild
from alliance_app.process_faults import ProcessFaults
from alliance_app.up import _wait_alive
from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig, with_keys
from alliance_net.bus.zenoh_bus import ZenohBus
from alliance_net.deployment import load_deployment
from alliance_net.keys import Keys
from alliance_net.launcher import read_meta
from alliance_net.messages import WorldControl, WorldFault, WorldTruth
from alliance_net.mission import Mission
from alliance_net.missions import package_of
from alliance_net.record import Record
from alliance_net.stopflag import StopFlag
from alliance_net.waiting import wait_until
from alliance_net.watch import FleetWatch

RECORD_WAIT = 10.0
"""Wall seconds an attached controller waits, after the run, for the fleet's recorder to
have written what the controller last saw."""


class AttachedFleet:
    """A :class:`chaos.fleet.Fleet` that ``alliance up`` started and runs."""

    def __init__(
        self, directory: Path, mission: Mission, echo: Callable[[str], None] = print
    ) -> None:
        meta_path = directory / "fleet.json"
        try:
            meta = read_meta(directory)
        except (OSError, msgspec.DecodeError) as exc:
            raise ValueError(f"{meta_path}: cannot read the fleet's description ({exc})") from None
        if meta.get("state") != "running":
            raise ValueError(f"{meta_path}: the fleet is not running (state {meta.get('state')!r})")
        self.echo = echo
        self.out = directory
        self.name = str(meta["fleet"])
        self.keys = keys = Keys(self.name)
        self.meta = meta
        self.pids = {
            (p["role"], p["id"]): int(p["pid"]) for p in meta["processes"] if p.get("exit") is None
        }
        if meta.get("mission") not in (None, mission.name):
            raise ValueError(
                f"{meta_path}: the fleet runs mission {meta.get('mission')!r}, "
                f"the scenario is for {mission.name!r}"
            )
        if meta.get("hosts"):  # a fleet across machines: a client of its router
            config = BusConfig(mode="client", listen=(), connect=tuple(meta["connect"]))
        else:
            config = BusConfig(connect=tuple(meta["connect"]))
        if meta.get("keys"):  # a secured fleet: join it with the chaos role's credentials
            config = with_keys(config, str(meta["keys"]), "chaos")
        self.bus = bus = ZenohBus(keys, Member("chaos", f"chaos-{os.getpid()}"), config)
        self.robots = mission.robots
        self.seed = int(meta.get("seed", 0))
        pkg = package_of(mission.name)
        self.state = state = FleetWatch(
            pkg.status_keys if pkg is not None else (),
            None if mission.spec.open_team else mission.robots,
        )
        state.follow(bus)
        bus.watch_members()
        bus.declare_alive()
        self.stop = StopFlag()
        self.faults: list[dict[str, Any]] = []
        self.extra_meta: dict[str, Any] = {}
        self.world_expected: list[tuple[str, str]] = []  # (no holds here: never waited on)
        self._restore: Callable[[], None] = lambda: None

    def __enter__(self) -> AttachedFleet:
        self._restore = self.stop.catch_signals()
        return self

    def __exit__(self, *exc: object) -> None:
        self.bus.close()
        self._restore()
        data = {"fleet": self.name, "faults": self.faults, **self.extra_meta}
        (self.out / "chaos.json").write_text(json.dumps(data, indent=2, default=str))
        seen = self.state.truth
        if seen is not None:  # the record is the fleet's: let it catch up with what we saw
            wait_until(lambda: _recorded_until(self.out) >= seen.sim_time, RECORD_WAIT)

    @property
    def holds(self) -> bool:
        return False  # the fleet's own launcher drives its world, if anything does

    @property
    def interrupted(self) -> bool:
        return self.stop.is_set()

    @property
    def sim_time(self) -> float:
        return self.state.sim_time

    def at(self) -> str:
        return self.state.at()

    def start(self) -> bool:
        """Wait until the fleet's clock is heard."""
        heard = wait_until(
            lambda: self.state.sim_time > 0.0 or self.stop.is_set(), 60.0, self.bus.dispatch
        )
        if self.stop.is_set():
            return False
        if not heard:
            raise RuntimeError(f"no clock from fleet {self.name} within 60 s")
        self.echo(f"attached to fleet {self.name} at sim time {self.sim_time:.2f} s")
        return True

    def poll(self, timeout: float = 0.1) -> str | None:
        self.bus.dispatch(timeout)
        if self.stop.is_set():
            return f"stopping on {self.stop.reason}"
        if ("world", "world") not in self.bus.members() and self.sim_time > 0:
            return "the fleet's world server has gone; stopping"
        return None

    def record_fault(self, kind: str, **detail: object) -> None:
        self.faults.append({"sim_time": self.sim_time, "wall": time.time(), "kind": kind, **detail})

    def _pid(self, role: str, member: str) -> int:
        pid = self.pids.get((role, member))
        if pid is None:
            raise ValueError(f"fleet {self.name} has no running {role} {member!r}")
        return pid

    def _ending(self, robot: str) -> None:
        """Say first that an agent is ended on purpose: the fleet's launcher then reports no
        crash, and a lockstep world stops waiting for it."""
        self.bus.publish(self.keys.world_control, WorldControl(gone=(robot,)))

    def signal(self, role: str, member: str, sig: signal.Signals) -> bool:
        if role == "agent" and sig in (signal.SIGKILL, signal.SIGTERM):
            self._ending(member)
        try:
            os.kill(self._pid(role, member), sig)
            done = True
        except ProcessLookupError:
            done = False
        note = "" if done else " (not running)"
        self.echo(f"{self.at()} fault: {sig.name} to {role} {member}{note}")
        self.record_fault(sig.name.lower(), role=role, robot=member)
        return done

    def kill(self, robot: str) -> None:
        self._ending(robot)
        os.kill(self._pid("agent", robot), signal.SIGKILL)
        self.echo(f"{self.at()} fault: agent {robot} killed (SIGKILL)")
        self.record_fault("kill", robot=robot)

    def seize(self, robot: str) -> None:
        self._ending(robot)
        os.kill(self._pid("agent", robot), signal.SIGKILL)
        self.bus.publish(
            self.keys.chaos_world, WorldFault(id=f"seize-{robot}", kind="remove_body", robot=robot)
        )
        self.echo(f"{self.at()} fault: {robot} seized (killed, body removed)")
        self.record_fault("seize", robot=robot)

    def restart(self, robot: str) -> None:
        raise ValueError(
            "restart needs the launcher; a scenario run with --attach cannot start processes"
        )

    def add(self, robot: str) -> None:
        raise ValueError(
            "add needs the launcher; a scenario run with --attach cannot start processes"
        )

    def replace(self, old: str, new: str) -> None:
        raise ValueError(
            "replace needs the launcher; a scenario run with --attach cannot start processes"
        )


def _recorded_until(out: Path) -> float:
    """The sim time of the last ground truth in a record (-1 when none)."""
    truths = (m.sim_time for _e, m in Record(out).messages(WorldTruth) if isinstance(m, WorldTruth))
    return max(truths, default=-1.0)


class AttachedDeployment(ProcessFaults, AttachedFleet):
    """An attached fleet across machines (``alliance up DEPLOYMENT``): every process fault,
    restart, add and replace included, is carried out by the host daemon of the victim's
    machine, as the fleet's own launcher would (:class:`ProcessFaults`). Each fault's entry
    names the host that carried it out."""

    fleet: DeployedProcesses

    def __init__(
        self, directory: Path, mission: Mission, echo: Callable[[str], None] = print
    ) -> None:
        AttachedFleet.__init__(self, directory, mission, echo)
        meta = self.meta
        try:
            deployment = load_deployment(str(meta["deployment"]), mission.robots)
        except (KeyError, OSError, ValueError) as exc:
            raise ValueError(f"{directory / 'fleet.json'}: its deployment: {exc}") from None
        self.mission = mission
        self.fleet = fleet = DeployedProcesses(
            deployment, directory, str(meta.get("launcher_host", "")), None, write=False
        )
        client = fleet.bind(self.bus)
        for p in meta["processes"]:
            fleet.children.append(
                RemoteChild(p["role"], p["id"], list(p["argv"]), p["host"], int(p["pid"]), client)
            )
        self.agent_argv = {r: list(a) for r, a in meta.get("agent_args", {}).items()}
        self._seized: set[str] = set()
        self._on_purpose: set[int] = set()
        missing = client.wait_hosts(30.0, self.stop)
        if missing and not self.stop.is_set():
            raise RuntimeError(f"the host daemons of {', '.join(missing)} are not on the bus")

    def wait_alive(self, members: list[tuple[str, str]]) -> None:
        _wait_alive(self.bus, self.fleet, members, 60.0, self.stop)

    def record_fault(self, kind: str, **detail: object) -> None:
        robot = str(detail.get("robot", ""))
        role = str(detail.get("role", "agent"))
        if robot:
            with contextlib.suppress(ValueError):
                detail["host"] = self.fleet.deployment.host_of(role, robot)
        AttachedFleet.record_fault(self, kind, **detail)


def attach(directory: Path, mission: Mission, echo: Callable[[str], None] = print) -> AttachedFleet:
    """The fleet of ``directory``: across machines (fleet.json names its hosts) or on this
    machine."""
    try:
        across = bool(read_meta(directory).get("hosts"))
    except (OSError, msgspec.DecodeError):
        across = False  # (AttachedFleet says what is wrong with the file)
    if across:
        return AttachedDeployment(directory, mission, echo)
    return AttachedFleet(directory, mission, echo)
