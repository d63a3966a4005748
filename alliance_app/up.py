"""``alliance up`` and ``alliance chaos``: a whole fleet on this machine, from one command.

:class:`FleetRun` starts the recorder, one agent per robot of the mission, then the world
server, each a fresh OS process connected to this launcher's Zenoh endpoint; waits until
all are alive; carries out process faults (kill, seize, restart, replace, signals); always
stops every child and writes ``fleet.json``. It is the :class:`chaos.fleet.Fleet` that the
chaos controller drives.

``alliance up`` is a scenario too: its ``--kill/--seize/--restart`` become faults, it stops
when the mission completes or at its duration, and it runs through the same controller
loop as ``alliance chaos`` (:func:`up_scenario`). Exit status 0 exactly when the mission
completed.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from alliance_app.deployed import DeployedProcesses
from alliance_app.host import ROUTER_READY
from alliance_app.process_faults import ProcessFaults
from alliance_app.scene import WORLD_FILE
from alliance_net.bus.base import Bus, Member
from alliance_net.bus.config import BusConfig, free_tcp_endpoint, with_keys
from alliance_net.bus.credentials import make_fleet_keys
from alliance_net.bus.zenoh_bus import BusOpenError, ZenohBus, open_when_reachable
from alliance_net.core.allocation import ALLOCATORS
from alliance_net.core.central import DISPATCHER
from alliance_net.deployment import Deployment
from alliance_net.keys import Keys
from alliance_net.launcher import Processes
from alliance_net.messages import AgentCrash, WorldControl
from alliance_net.mission import Mission
from alliance_net.missions import package_of
from alliance_net.stopflag import StopFlag
from alliance_net.waiting import wait_until
from alliance_net.watch import FleetWatch
from chaos.scenario import Kill, MissionComplete, Restart, Scenario, Seize

APP_COMMAND = (sys.executable, "-m", "alliance_app")
PEER_MESH_MAX = 24
"""The largest real-time team that runs peer to peer unless told otherwise (30 peers kept
real time on 2 cores; 60 did not all link within 60 s)."""
"""How the launcher starts a fleet's processes: this command line's own entry point."""


@dataclass
class Plan:
    mission: str
    fleet: str | None = None
    world: str | None = None
    """A world (name or file) instead of the mission's own (a scenario's ``world``)."""
    time_scale: float = 1.0
    seed: int | None = None
    duration: float | None = None
    out: Path | None = None
    knowledge: Path | None = Path("knowledge")
    """Where the robots keep their learned knowledge (None: in the run directory, so that
    every run starts from the same knowledge)."""
    seed_knowledge: Path | None = None
    """A folder of knowledge files copied into ``knowledge`` before the fleet starts, for
    each robot whose file is not there yet (a mission's shipped knowledge)."""
    kill: list[tuple[str, float]] = field(default_factory=list)
    seize: list[tuple[str, float]] = field(default_factory=list)
    """Kill the agent and take its body out of the arena (the paper's "seizing")."""
    restart: list[tuple[str, float]] = field(default_factory=list)
    start_timeout: float = 60.0
    restart_recorder: bool = False
    """Start the recorder again when it dies (the record goes on in the same file)."""
    expect_crashes: bool = False
    """A crash does not end the run (``alliance up --expect-crashes``: an agent killed by
    hand, say): it is recorded, and the robot stays down."""
    restart_crashed: bool = False
    """Start an agent that crashed again (off: it stays down, and the run ends in an error
    unless the scenario expects crashes)."""
    formulas: str = "mission"
    """L-ALLIANCE's δ_fast formulas for every agent (see Mission.with_formulas)."""
    allocator: str = "alliance"
    """Who decides which behavior set a robot runs: ``alliance``, or a baseline to compare
    against (``auction``, ``central``: then the launcher starts the dispatcher too)."""
    router: bool | None = None
    """Run the fleet through a Zenoh router (``alliance router``), every process its client,
    as a fleet across machines runs (True), or peer to peer (False); None: as
    :meth:`uses_router` picks."""
    secure: bool = False
    """Mutual TLS on every link, with credentials made for the run (``<out>/keys``): only
    the fleet's own processes can join it."""
    deployment: Deployment | None = None
    """A fleet across machines: every process started by the host daemon the deployment
    puts it on (``alliance host``), as a client of its router; the run directory is
    ``<out>/<run>`` on every host."""
    host: str | None = None
    """The deployment's host this launcher runs on (default: the recorder's, whose run
    directory then holds the record, fleet.json and the verdict together)."""
    run: str | None = None
    """The run's name under the deployment's ``out`` (default: the date and time)."""

    @property
    def holds(self) -> bool:
        """Whether the world is driven by holds (lockstep: the controller sets each one)."""
        return self.time_scale == 0

    def uses_router(self, robots: int) -> bool:
        """The topology: the plan's, else a router in lockstep (every message goes between a
        robot and the world, a star) and for teams of more than :data:`PEER_MESH_MAX`
        robots (a full mesh of peers is N² links: 60 peers did not all link within 60 s on
        2 cores), else peer to peer (one hop: the lowest latency)."""
        if self.router is not None:
            return self.router
        return self.time_scale == 0 or robots > PEER_MESH_MAX

    def run_seed(self, mission: Mission) -> int:
        """The one seed of the run: the plan's (the scenario's or ``--seed``), else the
        world file's."""
        return self.seed if self.seed is not None else mission.world.seed


def _open_client(keys: Keys, config: BusConfig, timeout: float) -> ZenohBus:
    """The launcher's client session to a deployment's router, tried for ``timeout`` s."""
    try:
        return open_when_reachable(
            keys, Member("launcher", "launcher"), config, lambda waited: waited < timeout
        )
    except BusOpenError:
        raise RuntimeError(
            f"cannot reach the deployment's router at {config.connect[0]}: is "
            "alliance host running on the router's host?"
        ) from None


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
                f"{option} {v!r}: expected ROBOT@SIM_SECONDS, such as robot-1@40"
            ) from None
    return out


def seed_knowledge(plan: Plan, mission: Mission) -> list[str]:
    """Copy the knowledge files of ``plan.seed_knowledge`` into ``plan.knowledge`` for the
    mission's robots that have none there yet; returns those robots."""
    source = plan.seed_knowledge
    if source is None or plan.knowledge is None or not source.is_dir():
        return []
    done = []
    for robot in mission.robots:
        name = f"{mission.spec.name}-{robot}.json"
        src, dst = source / name, plan.knowledge / name
        if src.is_file() and not dst.exists():
            plan.knowledge.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
            done.append(robot)
    return done


class FleetRun(ProcessFaults):
    """A running fleet this process started: its processes, its bus, what it has seen.

    The chaos controller drives it (for ``alliance chaos`` and ``alliance up`` alike).
    Signals (SIGINT, SIGTERM) set :attr:`stop`; leaving the ``with`` block always stops
    every child and writes ``fleet.json``.
    """

    def __init__(self, plan: Plan, mission: Mission, echo: Callable[[str], None] = print) -> None:
        self.plan = plan
        self.echo = echo
        self.mission = mission
        deployment = plan.deployment
        if deployment is not None:
            self.name = deployment.fleet
            run = plan.run or time.strftime("%Y%m%d-%H%M%S")
            self.out = deployment.out() / run
        else:
            self.name = plan.fleet or f"{mission.spec.name}-{os.getpid()}"
            self.out = plan.out or Path("runs") / self.name
        self.out.mkdir(parents=True, exist_ok=True)
        run_knowledge = plan.knowledge is None
        if plan.knowledge is None:
            plan.knowledge = self.out / "knowledge"
        # the world the run is in, for the viewers and snapshots of its record
        (self.out / WORLD_FILE).write_bytes(msgspec.json.encode(mission.world))
        self.seeded = seed_knowledge(plan, mission) if deployment is None else []
        """The robots whose knowledge came from ``plan.seed_knowledge`` in this run."""
        for robot, _ in plan.kill + plan.seize + plan.restart:
            self.check_robot(robot)
        secured: list[str] = []
        self.mesh: dict[str, str] = {}
        """Where each member of a fleet of peers listens (recorder, world, robots), that
        every other connects to: see :func:`mesh_endpoints`."""
        self.credentials: Path | None = None
        """The credentials folder of a secured fleet."""
        self.keys = keys = Keys(self.name)
        self.fleet: Processes | DeployedProcesses
        if deployment is not None:
            # every process a client of the deployment's router, started by the daemon of
            # its host; this launcher too is a client, on the host it runs on
            host = plan.host or deployment.host_of("recorder", "recorder")
            deployment.host(host)
            self.endpoint = deployment.connect(host)
            keys_dir = deployment.keys()
            if keys_dir is not None:
                self.credentials = keys_dir
                secured = ["--keys", str(keys_dir)]
            self.fleet = DeployedProcesses(
                deployment, self.out, host, plan.knowledge if run_knowledge else None
            )
            if plan.seed_knowledge is not None:
                self.fleet.knowledge_from = "shipped"
            config = BusConfig(
                mode="client",
                listen=(),
                connect=(self.endpoint,),
                faults=False,
                lease_ms=deployment.spec.lease_ms,
            )
            plan.router = True
        else:
            team = len(mission.robots)
            chosen = plan.router is not None
            plan.router = plan.uses_router(team)
            how = "as asked" if chosen else f"for {team} robots at time scale {plan.time_scale:g}"
            other = "--peer for peer to peer" if plan.router else "--router for a router"
            topology = "through a router" if plan.router else "peer to peer"
            echo(f"topology: {topology} ({how}; {other})")
            self.endpoint = free_tcp_endpoint()
            if plan.secure:
                self.credentials = self.out / "keys"
                make_fleet_keys(self.credentials, self.name, mission.robots)
                self.endpoint = "tls/" + self.endpoint.removeprefix("tcp/")
                secured = ["--keys", str(self.credentials)]
            if not plan.router:
                members = ["recorder", "world", *mission.robots]
                if plan.allocator == "central":
                    members.append(DISPATCHER)
                self.mesh = mesh_endpoints(members, tls=plan.secure)
            self.fleet = Processes(
                self.name, self.out, [self.endpoint, *self.mesh.values()], APP_COMMAND
            )
            if plan.router:
                # every process a client of one router, as across machines: the launcher
                # starts it first, and it is the fleet's one endpoint
                router = self.fleet.start(
                    "router",
                    "router",
                    self.fleet.argv(
                        "router", "--listen", self.endpoint, "--fleet", self.name, *secured
                    ),
                )
                self.fleet.wait_ready(router, ROUTER_READY, plan.start_timeout)
                config = BusConfig(mode="client", listen=(), connect=(self.endpoint,), faults=False)
            else:
                config = BusConfig(listen=(self.endpoint,), faults=False)
        if self.credentials is not None:
            config = with_keys(config, str(self.credentials), "launcher")
        # an observer: no transport fault touches what it hears
        self.bus = bus = (
            _open_client(keys, config, plan.start_timeout)
            if deployment is not None
            else ZenohBus(keys, Member("launcher", "launcher"), config)
        )
        if isinstance(self.fleet, DeployedProcesses):
            self.hosts = self.fleet.bind(bus)
        self.seed = plan.run_seed(mission)
        self.stop = StopFlag()
        pkg = package_of(mission.name)
        self.state = state = FleetWatch(
            pkg.status_keys if pkg is not None else (),
            None if mission.spec.open_team else mission.robots,
        )
        state.follow(bus)
        # a controller attached to this fleet ends agents itself, and says so to the world
        bus.subscribe(keys.world_control, WorldControl, lambda _k, c, s: self._gone(c, s))
        bus.watch_members()
        # the run's bounds for those that count per run (a secured fleet's router)
        bus.declare_alive()
        self.faults: list[dict[str, Any]] = []
        self.extra_meta: dict[str, Any] = {"mission": mission.spec.name, "seed": self.seed}
        if self.credentials is not None:
            # where an attached controller finds the chaos role's credentials
            self.extra_meta["keys"] = str(self.credentials.resolve())
        common = ["--fleet", self.name, "--connect", self.endpoint, *secured]
        if plan.router:
            common += ["--mode", "client"]
        self.common = common
        self.agent_argv = {
            r: self.fleet.argv(
                "agent",
                plan.mission,
                "--robot",
                r,
                *self.session_args(r),
                "--knowledge",
                str(plan.knowledge),
                "--seed",
                str(self.seed),
                *(("--formulas", plan.formulas) if plan.formulas != "mission" else ()),
                *(("--world", plan.world) if plan.world else ()),
                *(("--allocator", plan.allocator) if plan.allocator != "alliance" else ()),
            )
            for r in mission.robots
        }
        if plan.allocator == "central":
            # the dispatcher is started (and restarted) as an agent is: its own argv
            self.agent_argv[DISPATCHER] = self.fleet.argv(
                "dispatcher", plan.mission, *self.session_args(DISPATCHER)
            )
        self._recorder_argv = self.fleet.argv(
            "record", *self.session_args("recorder"), "--out", str(self.out)
        )
        self._seized: set[str] = set()
        self._on_purpose: set[int] = set()
        self._crashed: set[int] = set()
        """The process ids of agents already reported as crashed."""
        self._dead_since: dict[int, float] = {}
        self.world_expected: list[tuple[str, str]] = []
        """(world fault id, event) of every world directive this fleet sent itself."""
        self._restore: Callable[[], None] = lambda: None

    def session_args(self, member: str) -> list[str]:
        """The bus options of a member's command line: the fleet, its credentials, and
        where it connects (the launcher; in a fleet of peers, every other member too) and
        listens."""
        own = self.mesh.get(member)
        if own is None:
            return list(self.common)
        others = [e for m, e in self.mesh.items() if m != member]
        connects = [a for e in others for a in ("--connect", e)]
        return [*self.common, *connects, "--listen", own, "--or-free-port"]

    @property
    def robots(self) -> list[str]:
        return self.mission.robots

    @property
    def holds(self) -> bool:
        return self.plan.holds

    @property
    def interrupted(self) -> bool:
        return self.stop.is_set()

    def __enter__(self) -> FleetRun:
        self._restore = self.stop.catch_signals()
        return self

    def __exit__(self, *exc: object) -> None:
        self.bus.publish_stats(final=True)  # while the recorder still runs
        self.fleet.write_meta({"state": "stopping", **self.extra_meta})
        self.fleet.stop_all()
        self.bus.close()
        self._restore()
        self.fleet.write_meta({"faults": self.faults, **self.extra_meta})

    # -- starting ----------------------------------------------------------------------

    def start(self) -> bool:
        """Start recorder, agents and world; False if stopped by a signal meanwhile."""
        fleet, mission, plan = self.fleet, self.mission, self.plan
        self.echo(f"fleet {self.name}: mission {mission.spec.name}, record in {self.out}")
        deployed = isinstance(fleet, DeployedProcesses)
        if self.credentials is not None:
            self.echo(f"secured: mutual TLS on every link, credentials in {self.credentials}")
        elif deployed:
            self.echo(
                "open: any process that reaches the router can join this fleet"
                " (secure = true in the deployment: TLS)"
            )
        else:
            self.echo("open: any process of this machine can join this fleet (--secure: TLS)")
        try:
            if isinstance(fleet, DeployedProcesses):
                self._wait_hosts(fleet)
            fleet.start("recorder", "recorder", self._recorder_argv)
            self.wait_alive([("recorder", "recorder")])
            for r in mission.starting_robots:
                fleet.start("agent", r, self.agent_argv[r])
            self.wait_alive([("agent", r) for r in mission.starting_robots])
            if plan.allocator == "central":
                fleet.start(DISPATCHER, DISPATCHER, self.agent_argv[DISPATCHER])
                self.wait_alive([(DISPATCHER, DISPATCHER)])
            world_argv = [
                "world",
                mission.spec.world,
                *self.session_args("world"),
                "--time-scale",
                str(plan.time_scale),
            ]
            world_argv += ["--seed", str(self.seed)]
            if plan.holds:
                world_argv.append("--hold")
            if plan.allocator == "central":
                world_argv.append("--dispatcher")
            fleet.start("world", "world", fleet.argv(*world_argv))
            self.wait_alive([("world", "world")])
        except _Stopped:
            return False
        extra = 1 if plan.allocator == "central" else 0
        self.echo(f"all {2 + extra + len(mission.starting_robots)} processes alive; running")
        if plan.allocator != "alliance":
            self.echo(f"allocator: {plan.allocator} (a baseline to compare ALLIANCE against)")
        if isinstance(fleet, DeployedProcesses):
            # how an attached controller starts any robot's agent (restart, add, replace)
            self.extra_meta["agent_args"] = {
                r: fleet.portable(a) for r, a in self.agent_argv.items()
            }
        fleet.write_meta({"state": "running", **self.extra_meta})
        return True

    def _wait_hosts(self, fleet: DeployedProcesses) -> None:
        d = fleet.deployment
        self.echo(f"waiting for the host daemons: {', '.join(d.hosts)}")
        missing = self.hosts.wait_hosts(self.plan.start_timeout, self.stop)
        if self.stop.is_set():
            raise _Stopped
        if missing:
            raise RuntimeError(
                f"no host daemon on the bus after {self.plan.start_timeout:.0f} s for "
                + ", ".join(missing)
                + f" (run there: alliance host {d.source} --name {missing[0]})"
            )
        recorder_host = d.host_of("recorder", "recorder")
        if recorder_host != fleet.host:
            self.echo(
                f"the record is kept on {recorder_host}, in its {d.out()}/{self.out.name}; "
                "run alliance report there"
            )

    def wait_alive(self, members: list[tuple[str, str]]) -> None:
        _wait_alive(self.bus, self.fleet, members, self.plan.start_timeout, self.stop)

    # -- the loop --------------------------------------------------------------------------

    def poll(self, timeout: float = 0.1) -> str | None:
        """Dispatch the bus once; why the run should end now, if it should."""
        self.bus.dispatch(timeout)
        if self.stop.is_set():
            return f"stopping on {self.stop.reason}"
        recorder = self.fleet.child("recorder", "recorder")
        if recorder is not None and not recorder.alive() and self.plan.restart_recorder:
            self._restart_recorder(recorder.returncode)
        for role in ("world", "recorder"):
            c = self.fleet.child(role, role)
            if c is not None and not c.alive():
                return f"{role} exited with code {c.returncode}; stopping"
        self._look_for_crashes()
        return None

    def _gone(self, ctl: WorldControl, sender: str) -> None:
        """Agents another controller (an attached one) stopped on purpose: no crash. (The
        launcher's own word, heard back later, could name an agent started since.)"""
        if sender == self.bus.member.id:
            return
        for robot in ctl.gone:
            c = self.fleet.child(self.role_of(robot), robot)
            if c is not None:
                self._on_purpose.add(c.pid)

    def _look_for_crashes(self) -> None:
        """An agent that ended with no fault to end it has crashed: say so on the bus (the
        record, the status line and the verdict have it from there), tell a lockstep world
        to stop waiting for it, and start it again if the plan says so. An end is judged
        ``CRASH_GRACE`` wall seconds after it is seen, so that an attached controller's
        word that it ended the agent on purpose has come."""
        members = [*self.robots, *([DISPATCHER] if self.plan.allocator == "central" else [])]
        now = time.monotonic()
        for robot in members:
            c = self.fleet.child(self.role_of(robot), robot)
            if c is None or c.alive() or c.pid in self._crashed:
                continue
            if c.pid in self._on_purpose:
                continue
            seen = self._dead_since.setdefault(c.pid, now)
            if now - seen < CRASH_GRACE:
                continue  # (a lockstep world waits for it meanwhile: see WorldServer.live)
            self._crashed.add(c.pid)
            code = c.returncode
            log = getattr(c, "log", None)
            lines = log_tail(Path(log.name)) if log is not None else ()
            crash = AgentCrash(
                robot=robot,
                sim_time=self.sim_time,
                code=code,
                cause=crash_cause(code, lines),
                traceback=lines,
                restarted=self.plan.restart_crashed,
            )
            self._control(gone=(robot,))
            self.bus.publish(self.keys.crashes, crash)
            self.state.on_crash(crash)
            self.echo(f"{self.at()} agent {robot} CRASHED ({crash.cause}): {crash.last_line}")
            self.record_fault("crash", robot=robot, code=code, cause=crash.cause)
            if self.plan.restart_crashed:
                self.restart(robot)

    def _restart_recorder(self, code: int | None) -> None:
        """The recorder died: start it again, the world paused meanwhile; it appends to the
        same record, so nothing written before is lost (what went by while it was down is)."""
        self.bus.publish(self.keys.world_control, WorldControl(paused=True))
        member = ("recorder", "recorder")
        # the dead recorder's token may still be listed (until its lease runs out): wait
        # for the new one's token, or the run could go on, and end, before it records
        before = {member: self.bus.token_puts[member]}
        try:
            self.fleet.start("recorder", "recorder", self._recorder_argv)
            _wait_alive(self.bus, self.fleet, [member], self.plan.start_timeout, self.stop, before)
        finally:
            self.bus.publish(self.keys.world_control, WorldControl(paused=False))
        self.echo(f"{self.at()} the recorder exited with code {code}; started it again")
        self.record_fault("recorder_restart", robot="", code=code)


CRASH_GRACE = 1.0
"""Wall seconds between seeing an agent ended and calling it a crash (an attached
controller that ended it says so on the bus meanwhile)."""
EXIT_CRASHED = 70
"""The exit status of an agent whose behaviors (or the agent itself) raised."""
TAIL_LINES = 8
"""How many of a crashed agent's last log lines its crash report keeps."""


def log_tail(path: Path, lines: int = TAIL_LINES) -> tuple[str, ...]:
    """The last lines of a log: from its last traceback on, when it has one."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 16384))
            text = f.read().decode("utf-8", "replace")
    except OSError:
        return ()
    start = text.rfind("Traceback (most recent call last)")
    kept = [
        ln.rstrip()
        for ln in text[max(0, start) :].splitlines()
        if ln.strip(" ^~")  # (not the lines that only point at a part of the one above)
    ]
    return tuple(kept[-lines:])


def crash_cause(code: int | None, lines: tuple[str, ...]) -> str:
    """What ended an agent, in words, from its exit status and its log's last lines."""
    if code is not None and code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    if code == EXIT_CRASHED or any(ln.startswith("Traceback") for ln in lines):
        return "exception"
    return f"exit status {code}"


def mesh_endpoints(members: list[str], tls: bool = False) -> dict[str, str]:
    """A loopback endpoint for each member of a fleet of peers, on a port free a moment
    ago, for every other member to connect to.

    Zenoh peers find each other by gossip, but a peer tries a gossiped peer only once:
    if that one attempt fails (on a loaded machine a handshake can), the two never link,
    and as peers do not forward for each other, each goes on without ever hearing the
    other. An endpoint in a session's own ``connect`` list Zenoh tries until it links,
    and again whenever the link is lost (a restarted member listens on its port again).
    """
    proto = "tls" if tls else "tcp"
    with contextlib.ExitStack() as held:  # all bound at once: no port given twice
        ports = []
        for _ in members:
            s = held.enter_context(socket.socket(socket.AF_INET, socket.SOCK_STREAM))
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    return {m: f"{proto}/127.0.0.1:{port}" for m, port in zip(members, ports, strict=True)}


def up_scenario(plan: Plan, mission: Mission) -> Scenario:
    """``alliance up`` as a scenario: its kills, seizes and restarts at their sim times,
    stopping when the mission completes (or at the duration), judged by completion alone."""
    faults: list[Kill | Seize | Restart] = []
    for i, (robot, t) in enumerate(sorted(plan.kill, key=lambda x: x[1])):
        faults.append(Kill(id=f"kill-{i + 1}-{robot}", robot=robot, at=t))
    for i, (robot, t) in enumerate(sorted(plan.seize, key=lambda x: x[1])):
        faults.append(Seize(id=f"seize-{i + 1}-{robot}", robot=robot, at=t))
    for i, (robot, t) in enumerate(sorted(plan.restart, key=lambda x: x[1])):
        faults.append(Restart(id=f"restart-{i + 1}-{robot}", robot=robot, at=t))
    faults.sort(key=lambda f: f.at or 0.0)
    if plan.allocator not in ALLOCATORS:
        raise ValueError(f"--allocator: one of {list(ALLOCATORS)}, not {plan.allocator!r}")
    return Scenario(
        name=f"up-{mission.name}",
        allocator=plan.allocator,  # type: ignore[arg-type]
        crashes="expected" if plan.expect_crashes else "error",
        mission=mission.name,
        duration=plan.duration if plan.duration is not None else math.inf,
        seed=plan.seed,
        time_scale=plan.time_scale,
        stop_on_complete=True,
        faults=list(faults),
        expect=[MissionComplete(name="the mission completes")],
    )


def _wait_alive(
    bus: Bus,
    fleet: Processes | DeployedProcesses,
    members: list[tuple[str, str]],
    timeout: float,
    stop: StopFlag,
    tokens_before: dict[tuple[str, str], int] | None = None,
) -> None:
    """Until every member is alive on the bus (with ``tokens_before``: until a token of it
    has come since those counts); a child that exits, or a stop, ends it."""
    before = tokens_before or {}

    def up(m: tuple[str, str]) -> bool:
        if m in before:
            return bus.token_puts[m] > before[m]
        return m in bus.members()

    def ready() -> bool:
        if stop.is_set():
            raise _Stopped
        for role, member in members:
            c = fleet.child(role, member)
            if c is not None and not c.alive():
                raise RuntimeError(
                    f"{role} {member} exited with code {c.returncode} (see {fleet.out}/logs)"
                )
        return all(up(m) for m in members)

    if not wait_until(ready, timeout, bus.dispatch):
        missing = [m for m in members if not up(m)]
        raise RuntimeError(f"not alive after {timeout} s: {missing} (see {fleet.out}/logs)")


class _Stopped(Exception):
    """A stop signal arrived while the fleet was starting."""
