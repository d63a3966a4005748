"""The wire protocol: every message any process sends, as frozen, tagged msgspec Structs.

Each message carries ``v``, the schema version. Rules for evolving the schema: new fields
get defaults, existing fields never change type, and a message with another version is
rejected by the decoder (counted and dropped, see :mod:`alliance_net.codec`).

The ALLIANCE broadcast itself is :class:`Activity`: "robot r works on task t".
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from alliance_net.core.trace import TickTrace

SCHEMA_VERSION = 1

Version = Annotated[int, msgspec.Meta(ge=SCHEMA_VERSION, le=SCHEMA_VERSION)]
Id = Annotated[str, msgspec.Meta(min_length=1, max_length=128)]
Time = Annotated[float, msgspec.Meta(ge=0.0)]
Scalar = str | int | float | bool


class Message(msgspec.Struct, frozen=True, kw_only=True, tag_field="type"):
    """Base of every wire message (``type`` names the kind on the wire)."""

    v: Version = SCHEMA_VERSION


class Activity(Message, tag="activity", frozen=True, kw_only=True):
    """The ALLIANCE broadcast, sent at rate ρ while a behavior set is active."""

    robot: Id
    task: Id
    behavior_set: Id
    seq: int = 0
    sim_time: Time = 0.0
    since: Time = 0.0
    """When the behavior set became active (for extension R4)."""


class MissionEvent(Message, tag="event", frozen=True, kw_only=True):
    """A mission-level message from a robot: "ready at station 2", "load delivered"."""

    robot: Id
    kind: Id
    seq: int = 0
    sim_time: Time = 0.0
    data: dict[str, Scalar] = msgspec.field(default_factory=dict)


class Allocation(Message, tag="alloc", frozen=True, kw_only=True):
    """A baseline allocator's message (never ALLIANCE's), on ``robot/<sender>/alloc``.

    The auction (MURDOCH-style): ``announce`` a task's auction, ``bid`` on it (``fitness``),
    ``award`` it to a robot (``to``), a contract ``heartbeat`` every τ from its holder, and
    ``release`` when the holder gives it up. The central dispatcher: each robot's
    ``state`` (the tasks it could do now, with their ``costs``, and its active task in
    ``task``), and the dispatcher's ``order`` (``to`` a robot: run ``task``, or none)."""

    robot: Id
    """The sender: a robot, or ``dispatcher``."""
    kind: Literal["announce", "bid", "award", "heartbeat", "release", "state", "order"]
    seq: int = 0
    sim_time: Time = 0.0
    task: str = ""
    auction: str = ""
    """The auction it belongs to (``<announcer>/<number>``)."""
    fitness: float = 0.0
    to: str = ""
    since: float = 0.0
    """heartbeat: when the holder's contract began (the older contract wins a conflict)."""
    costs: dict[str, float] = msgspec.field(default_factory=dict)
    """state: task → the robot's expected time for it, for each task it could do now."""


Broadcast = Activity | MissionEvent | Allocation
"""What robots broadcast to each other (the peer keys ``robot/*/activity``,
``robot/*/event`` and a baseline allocator's ``robot/*/alloc``)."""

CHANNELS = {Activity: "activity", MissionEvent: "event", Allocation: "alloc"}
"""The key (``robot/<sender>/<channel>``) each kind of broadcast goes on."""
RANKS = {Activity: 0, MissionEvent: 1, Allocation: 2}
"""Among broadcasts sent at one sim time by one sender, the order a receiver applies them."""


def channel(m: Broadcast) -> str:
    """The channel a broadcast goes on: ``activity``, ``event`` or ``alloc``."""
    return CHANNELS[type(m)]


def rank(m: Broadcast) -> int:
    return RANKS[type(m)]


class Pose(msgspec.Struct, frozen=True, array_like=True):
    x: float
    y: float
    heading: float


class SensorFrame(Message, tag="sense", frozen=True, kw_only=True):
    """What one robot's sensors read at one world step."""

    robot: Id
    seq: int = 0
    sim_time: Time = 0.0
    pose: Pose | None = None
    """Position from the positioning system (with its noise); None if it has none."""
    lockstep: bool = False
    """The world runs in lockstep: it is the radio (teammates' broadcasts come in
    ``inbox``, not over the bus) and fault delays are sim seconds."""
    alive: tuple[str, ...] | None = None
    """Lockstep: the robots the world counts as live at this step (the step at which a
    teammate is seen gone depends on the scenario, not on the operating system)."""
    inbox: tuple[Broadcast, ...] = ()
    """Lockstep: the teammates' broadcasts the world delivers at this step, in the order
    the robot applies them (sent sim time, sender, activity before event, number), after
    the fault layer's decisions for this receiver."""
    ir: tuple[float, ...] = ()
    """IR ranges in metres, one per ray, in the body type's order; inf means nothing seen."""
    bump: tuple[bool, ...] = ()
    beam: bool = False
    """Gripper break-beam."""
    gripper: Literal["open", "closed"] = "open"
    zones: tuple[str, ...] = ()
    """Zones the robot is inside (virtual sensors)."""
    extra: dict[str, Scalar] = msgspec.field(default_factory=dict)


class ActuatorCommand(Message, tag="cmd", frozen=True, kw_only=True):
    """Wheel speeds (m/s) and gripper; the world stops a robot whose commands stop."""

    robot: Id
    seq: int = 0
    sim_time: Time = 0.0
    left: float = 0.0
    right: float = 0.0
    gripper: Literal["open", "close", "hold"] = "hold"
    lift: float = 0.0
    task: str = ""
    """The task active when the robot answered (the world reports it at a hold)."""
    outbox: tuple[Broadcast, ...] = ()
    """Lockstep: what the robot broadcast while answering this frame (also published on
    its own keys); the world delivers it to the teammates at their next frames."""


class MotivationTrace(Message, tag="trace", frozen=True, kw_only=True):
    """One decision tick of one robot, for the record and the plots."""

    robot: Id
    seq: int = 0
    trace: TickTrace


class Clock(Message, tag="clock", frozen=True, kw_only=True):
    """Simulated time, published by the world server."""

    sim_time: Time = 0.0
    step: int = 0
    time_scale: float = 1.0
    """Sim seconds per wall second (0 when the world runs as fast as it can)."""
    held: bool = False
    """The world has stopped at its hold time (see :class:`WorldControl`)."""
    active: dict[str, str] = msgspec.field(default_factory=dict)
    """At a hold: the task each robot had active in its answer to this step."""


class BodyState(msgspec.Struct, frozen=True, array_like=True):
    id: str
    kind: str
    x: float
    y: float
    heading: float


class WorldState(Message, tag="state", frozen=True, kw_only=True):
    """A low-rate snapshot of every body and object, for viewers."""

    sim_time: Time = 0.0
    bodies: tuple[BodyState, ...] = ()


class WorldTruth(Message, tag="truth", frozen=True, kw_only=True):
    """Ground truth of task progress: for the record and the checks, never for robots."""

    sim_time: Time = 0.0
    progress: dict[str, float] = msgspec.field(default_factory=dict)
    complete: bool = False


FaultKind = Literal["drop", "delay", "duplicate", "reorder", "partition"]

MAX_DIRECTIVE_LIFETIME = 60.0
"""Wall seconds a transport fault directive lives at most without being renewed."""

Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Burst = Annotated[float, msgspec.Meta(ge=0.0, lt=1.0)]
WireDelay = Annotated[float, msgspec.Meta(ge=0.0, le=60.0)]
FaultTime = Literal["auto", "sim", "wall"]
"""A transport delay or jitter, seconds (60 at the most)."""


class Scope(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Which messages a fault touches: key pattern (relative to the fleet prefix, with
    ``*`` for one chunk and ``**`` for any number), senders and receivers (member ids;
    empty means all)."""

    keys: str = "**"
    senders: tuple[str, ...] = ()
    receivers: tuple[str, ...] = ()


class TransportSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A transport fault as a scenario writes it: exactly the fields (and limits) of the
    :class:`FaultDirective` that carries it, which is built from it (:meth:`FaultDirective.of`),
    so what a scenario file validates is what every receiver accepts."""

    kind: FaultKind
    scope: Scope = msgspec.field(default_factory=Scope)
    probability: Probability = 0.0
    """drop / duplicate / reorder: chance per message."""
    burst: Burst = 0.0
    """drop: chance that a drop is followed by another (Gilbert model); 0 = independent."""
    delay: WireDelay = 0.0
    """delay: mean added latency (s); reorder: how long a held message waits at most."""
    jitter: WireDelay = 0.0
    groups: tuple[tuple[str, ...], ...] = ()
    """partition: members in different groups cannot hear each other."""
    time: FaultTime = "auto"
    """What ``delay`` and ``jitter`` count: ``sim`` or ``wall`` seconds; ``auto``, sim
    seconds in a lockstep world and wall seconds in a real-time one."""


class FaultDirective(Message, tag="fault", frozen=True, kw_only=True):
    """A transport fault that every process applies to what it receives.

    ``lifetime`` seconds (wall clock) after ``issued``, the fault heals by itself unless
    the controller renews it by publishing the same ``id`` again.
    """

    id: Id
    kind: FaultKind
    scope: Scope = msgspec.field(default_factory=Scope)
    probability: Probability = 0.0
    burst: Burst = 0.0
    delay: WireDelay = 0.0
    jitter: WireDelay = 0.0
    groups: tuple[tuple[str, ...], ...] = ()
    time: FaultTime = "auto"
    seed: int = 0
    from_sim: float = 0.0
    """Only messages sent at this sim time or later (lockstep: just after the hold at which
    the fault was injected, whenever a receiver happens to read them)."""
    issued: float = 0.0
    lifetime: Annotated[float, msgspec.Meta(gt=0.0, le=MAX_DIRECTIVE_LIFETIME)] = 10.0
    """Bounded: a directive that is not renewed heals within a minute at the most, so one
    forged directive cannot stop a fleet for long (a longer one is malformed, dropped)."""

    @classmethod
    def of(
        cls,
        id: str,
        spec: TransportSpec,
        *,
        seed: int,
        issued: float,
        lifetime: float,
        from_sim: float = 0.0,
    ) -> FaultDirective:
        return cls(
            id=id,
            **msgspec.structs.asdict(spec),
            seed=seed,
            issued=issued,
            lifetime=lifetime,
            from_sim=from_sim,
        )

    def spec(self) -> TransportSpec:
        fields = {f: getattr(self, f) for f in TransportSpec.__struct_fields__}
        return TransportSpec(**fields)


class HealDirective(Message, tag="heal", frozen=True, kw_only=True):
    """Undo the named faults at once (all of them when ``ids`` is empty)."""

    ids: tuple[str, ...] = ()


class ProcessControl(Message, tag="ctl", frozen=True, kw_only=True):
    """A request to a host daemon (``alliance host``), on ``host/<name>/ctl``:

    - ``start``: start ``role``/``id`` with ``args`` (after the daemon's own command; the
      words ``@out``, ``@knowledge``, ``@keys`` and ``@connect`` become that host's run
      directory, knowledge folder, credentials and router endpoint); ``knowledge_from =
      "shipped"`` first copies the mission's shipped knowledge of the robot, if the host
      has none;
    - ``signal``: send ``signal`` to it (SIGKILL waits until it is gone);
    - ``stop``: SIGTERM (thawed first), a grace, SIGKILL; ``id = "*"``: every process of
      that role (``role = "*"``: every process but the router);
    - ``status``: only the report;
    - ``exit``: stop everything, the router last, and end the daemon.

    The daemon answers each request with a :class:`HostReport` whose ``reply_to`` is
    (``requester``, ``seq``); a request sent again with the same numbers is not done twice.
    """

    request: Literal["start", "stop", "signal", "status", "exit"] = "signal"
    role: Id = "agent"
    id: Id
    signal: str = "SIGTERM"
    args: tuple[str, ...] = ()
    requester: str = ""
    seq: int = 0
    knowledge_from: str = ""
    grace: float = 5.0
    run: str = ""
    """The run it belongs to: a started process's output goes to ``<out>/<run>/logs``."""


class AgentCrash(Message, tag="crash", frozen=True, kw_only=True):
    """An agent that ended with no fault to end it (an exception, a signal, an exit of its
    own), as the launcher that started it saw it, on ``launcher/crash``."""

    robot: Id
    sim_time: Time = 0.0
    """The fleet's sim time when the launcher saw the agent gone."""
    code: int | None = None
    """Its exit status (negative: the signal that ended it)."""
    cause: str = ""
    """What ended it, in words: ``exception``, ``signal SIGSEGV``, ``exit status 3``."""
    traceback: tuple[str, ...] = ()
    """The last lines of its log (the traceback of an exception)."""
    restarted: bool = False
    """Whether the launcher started it again (``--restart-crashed``)."""

    @property
    def last_line(self) -> str:
        return self.traceback[-1] if self.traceback else self.cause


class HostProcess(msgspec.Struct, frozen=True, array_like=True):
    role: str
    id: str
    pid: int
    started: float
    exit: int | None = None
    """Its exit status once it has ended (negative: the signal that ended it)."""


class HostReport(Message, tag="host", frozen=True, kw_only=True):
    """What a host daemon runs, on ``host/<name>/status``: every second, on every change,
    and in answer to a request (``reply_to``, ``ok``, ``error``, ``pid``)."""

    host: Id
    pid: int
    """The daemon's own process id."""
    processes: tuple[HostProcess, ...] = ()
    reply_to: tuple[str, int] = ("", 0)
    ok: bool = True
    error: str = ""
    result: int = 0
    """The started process's pid (start), whether a signal reached one (signal: 1 or 0)."""
    exiting: bool = False


WorldFaultKind = Literal[
    "sensor_off",
    "sensor_noise",
    "weaken",
    "hold",
    "remove_body",
    "add_body",
    "add_object",
    "remove_object",
]
OBJECT_FAULTS = ("add_object", "remove_object")
"""The world faults that act on an object rather than a robot."""
MaybeId = Annotated[str, msgspec.Meta(max_length=128)]


class WorldFaultSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A world fault as a scenario writes it: the fields of :class:`WorldFault` but its id.

    - ``sensor_off``: ``robot``'s ``sensor`` reads nothing (``ir:side`` names all side IRs,
      ``ir:front:left`` one ray, or ``bump``, ``beam``, ``pose``);
    - ``sensor_noise``: adds ``amount`` (relative for IRs, metres for ``pose``) of noise;
    - ``weaken``: the robot's drive keeps ``amount`` (0..1) of its speed and force;
    - ``hold``: the robot cannot move (interference);
    - ``remove_body``: the body ``robot`` leaves the world;
    - ``add_body``: a body ``robot`` of ``body_type`` appears at ``position``/``heading``
      (a spare robot of the world file when ``body_type`` is empty);
    - ``add_object``: an object ``object`` appears at ``position``, of the kind, size and
      mass of the object ``like`` (a pile grows);
    - ``remove_object``: the object ``object`` leaves the world (a pile shrinks).

    ``robot`` is required by every kind but the two object kinds, which take none.
    """

    kind: WorldFaultKind
    robot: MaybeId = ""
    sensor: str = ""
    amount: float = 0.0
    body_type: str = ""
    position: tuple[float, float] | None = None
    heading: float = 0.0
    object: MaybeId = ""
    like: MaybeId = ""


class WorldFault(Message, tag="world_fault", frozen=True, kw_only=True):
    """A fault the world server applies to the physical world (see :class:`WorldFaultSpec`)."""

    id: Id
    kind: WorldFaultKind
    robot: MaybeId = ""
    sensor: str = ""
    amount: float = 0.0
    body_type: str = ""
    position: tuple[float, float] | None = None
    heading: float = 0.0
    object: MaybeId = ""
    like: MaybeId = ""

    @classmethod
    def of(cls, id: str, spec: WorldFaultSpec) -> WorldFault:
        return cls(id=id, **msgspec.structs.asdict(spec))


class WorldHeal(Message, tag="world_heal", frozen=True, kw_only=True):
    """Undo the named world faults (all when ``ids`` is empty)."""

    ids: tuple[str, ...] = ()


class WorldControl(Message, tag="world_ctl", frozen=True, kw_only=True):
    """Pause or resume the world (the launcher pauses it while an agent starts, so a
    lockstep world does not run ahead of a robot that is still booting)."""

    paused: bool | None = None
    """Pause (True) or resume (False) the world; None leaves it as it is."""
    hold_at: float | None = None
    """Lockstep: step up to this sim time, then hold until told again (the chaos controller
    injects each fault at a hold, so it happens at its sim time exactly)."""
    gone: tuple[str, ...] = ()
    """Robots whose agents were stopped on purpose: the lockstep barrier stops waiting for
    them at once (what teammates broadcast meanwhile waits in the world for them)."""
    back: tuple[str, ...] = ()
    """Robots whose agents were thawed: time waits for their first answer, and their next
    frame brings what teammates broadcast while they were stopped."""
    started: tuple[str, ...] = ()
    """Robots whose agents were started again (new processes): time waits for their first
    answer, and they hear only what is broadcast from then on."""


class WorldEvent(Message, tag="world_event", frozen=True, kw_only=True):
    """The world server's record of a fault applied, healed or rejected."""

    sim_time: Time = 0.0
    event: Literal["applied", "healed", "rejected"]
    fault: Id
    kind: str
    robot: str = ""
    detail: str = ""


class BusStats(Message, tag="stats", frozen=True, kw_only=True):
    """A member's bus counters, published now and then and when its bus closes, so the
    record says what each process received, dropped as malformed and lost to faults."""

    role: Id
    id: Id
    counters: dict[str, int] = msgspec.field(default_factory=dict)
    malformed: dict[str, int] = msgspec.field(default_factory=dict)
    """Payloads dropped as malformed, per subscribed key expression."""
    final: bool = False
    """Sent when the bus closed (the last word of that member)."""
    faults: tuple[str, ...] = ()
    """The transport faults in force at this member (sent at once when they change)."""
    rejected: dict[str, int] = msgspec.field(default_factory=dict)
    """What a secured fleet refused at this member (its router): failed TLS handshakes
    (``handshake: <why>``) and messages its access control denied (``denied <certificate
    name> <what> <key>``), with how many times."""


ALL_TYPES: tuple[type[Message], ...] = (
    Activity,
    MissionEvent,
    Allocation,
    AgentCrash,
    SensorFrame,
    ActuatorCommand,
    MotivationTrace,
    Clock,
    WorldState,
    WorldTruth,
    FaultDirective,
    HealDirective,
    ProcessControl,
    HostReport,
    WorldFault,
    WorldHeal,
    WorldControl,
    WorldEvent,
    BusStats,
)
