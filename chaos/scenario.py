"""A fault-injection scenario: a mission, a timeline of faults, and what must then hold.

A TOML file (shipped ones are found by name, see :mod:`alliance_net.missions`) decoded by
msgspec straight into tagged unions: each fault kind and each expectation kind is a
Struct of its own, with only its own fields, chosen by ``kind``. A transport fault's
description is the wire's own :class:`~alliance_net.messages.TransportSpec` and a world
fault's the wire's :class:`~alliance_net.messages.WorldFaultSpec`, so one set of limits
exists: what validates here is what every receiver accepts.

Times are sim seconds. A fault happens ``at`` a time, or ``when`` a trigger fires: a robot
activates a task, or a ground-truth value reaches a level. :func:`check_against` then
checks a scenario against its mission and world (robots, body types, tasks, times within
the duration, fault ids) before any process starts. Errors name the file, the field and
what was expected.
"""

from __future__ import annotations

import random
from typing import Annotated, Any, Literal

import msgspec

from alliance_net.errors import ConfigError, field_error, load_toml
from alliance_net.messages import OBJECT_FAULTS, TransportSpec, WorldFaultSpec
from alliance_net.mission import Mission

NonNegative = Annotated[float, msgspec.Meta(ge=0.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0)]
Robot = Annotated[str, msgspec.Meta(min_length=1)]
FaultId = Annotated[str, msgspec.Meta(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")]
Scalar = str | int | float | bool
FIXED_MEMBERS = ("world", "recorder", "launcher", "dispatcher")
"""Member ids of a fleet that are not robots (a partition group may name them)."""


class Strict(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    pass


class Activated(Strict, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A robot activates a behavior set of ``task``: the named robot, or (``robot``
    empty) whichever robot does first; a fault that names no robot then acts on that
    one ("hold whoever takes the watch")."""

    robot: str = ""
    task: str


class Reached(Strict, frozen=True, forbid_unknown_fields=True, kw_only=True):
    key: str
    at_least: float


class Trigger(Strict, frozen=True, forbid_unknown_fields=True, kw_only=True):
    activated: Activated | None = None
    reached: Reached | None = None
    after: NonNegative = 0.0
    """Only from this sim time on."""


class Repeat(Strict, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A seeded random schedule: the fault again every ``every`` ± ``spread`` sim seconds,
    ``count`` times in all, on a robot drawn from ``robots`` each time (when given). A
    draw that falls after the scenario's end is not scheduled, nor is a recovery that would
    (the run is over by then; stopping the fleet thaws what is frozen)."""

    every: Positive
    spread: NonNegative = 0.0
    count: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 1
    robots: list[str] = msgspec.field(default_factory=list)
    first: Literal["after", "at"] = "after"
    """When the first one happens: ``every`` after ``at`` (the default), or at ``at``."""
    recover_after: Positive | None = None
    """Pair each fault with its recovery this many sim seconds later, on the same robot:
    a freeze is thawed, a kill, seize or stop restarted, a transport or world fault
    healed (ids ``<id>-<n>-recover``)."""


# -- faults: one Struct a kind ----------------------------------------------------------


class FaultBase(Strict, frozen=True, forbid_unknown_fields=True, kw_only=True, tag_field="kind"):
    id: FaultId
    at: NonNegative | None = None
    when: Trigger | None = None
    repeat: Repeat | None = None
    robot: str = ""
    """The robot a process fault acts on (required for those kinds, unless a repeat draws
    it from its ``robots``)."""

    @property
    def kind(self) -> str:
        return str(self.__struct_config__.tag)


class Kill(FaultBase, tag="kill", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """SIGKILL the robot's agent; its body stays where it is."""


class Seize(FaultBase, tag="seize", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Kill the agent and take its body out of the arena (the paper's seizing)."""


class Restart(FaultBase, tag="restart", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Start the robot's agent again (and put back its body if it was seized)."""


class Add(FaultBase, tag="add", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Put the spare robot ``robot`` into the arena, where the world file places it, and
    start its agent: a new member joins the team mid-run."""


class Replace(FaultBase, tag="replace", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Take ``robot`` out; the spare robot ``by`` (perhaps another type) takes its place."""

    by: Robot


class Freeze(FaultBase, tag="freeze", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """SIGSTOP the agent (thawed by a ``thaw``, a ``heal`` naming it, or the end)."""


class Thaw(FaultBase, tag="thaw", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """SIGCONT the agent."""


class Stop(FaultBase, tag="stop", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """SIGTERM the agent: a graceful stop."""


class Transport(FaultBase, tag="transport", frozen=True, forbid_unknown_fields=True, kw_only=True):
    transport: TransportSpec


class WorldChange(FaultBase, tag="world", frozen=True, forbid_unknown_fields=True, kw_only=True):
    world: WorldFaultSpec


class Heal(FaultBase, tag="heal", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Undo the named earlier faults (transport and world faults, freezes)."""

    heals: list[str] = msgspec.field(default_factory=list)


Fault = (
    Kill | Seize | Restart | Add | Replace | Freeze | Thaw | Stop | Transport | WorldChange | Heal
)
PROCESS_FAULTS = (Kill, Seize, Restart, Add, Replace, Freeze, Thaw, Stop)


# -- expectations: one Struct a kind ----------------------------------------------------


class ExpectBase(Strict, frozen=True, forbid_unknown_fields=True, kw_only=True, tag_field="kind"):
    name: str = ""

    @property
    def kind(self) -> str:
        return str(self.__struct_config__.tag)

    @property
    def title(self) -> str:
        return self.name or self.kind


class MissionComplete(
    ExpectBase, tag="mission_complete", frozen=True, forbid_unknown_fields=True, kw_only=True
):
    within: Positive | None = None


class Takeover(ExpectBase, tag="takeover", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """After fault ``after``, a robot other than its victim activates ``task`` within
    ``within`` sim seconds (``robot``: that one)."""

    after: str
    task: str
    within: Positive
    robot: str = ""


class Advances(ExpectBase, tag="advances", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A truth value grows by at least ``by`` within ``within`` s of fault ``after``."""

    after: str
    key: str
    within: Positive
    by: float = 0.0


class Value(ExpectBase, tag="value", frozen=True, forbid_unknown_fields=True, kw_only=True):
    key: str
    min: float | None = None
    max: float | None = None
    of: Literal["end", "max_abs", "min", "max"] = "end"
    until: float | None = None
    """Only the reports up to this sim time."""


class KeepsTask(
    ExpectBase, tag="keeps_task", frozen=True, forbid_unknown_fields=True, kw_only=True
):
    robot: Robot
    tasks: list[str]


class NoDuplicate(
    ExpectBase, tag="no_duplicate", frozen=True, forbid_unknown_fields=True, kw_only=True
):
    task: str = ""
    longer_than: NonNegative = 0.0


class RateRatio(
    ExpectBase, tag="rate_ratio", frozen=True, forbid_unknown_fields=True, kw_only=True
):
    """rate(during)/rate(before) of the robot's activations of ``task`` is at most ``max``."""

    robot: Robot
    task: str
    before: tuple[float, float]
    during: tuple[float, float]
    max: float | None = None


class OnTask(ExpectBase, tag="on_task", frozen=True, forbid_unknown_fields=True, kw_only=True):
    robot: Robot
    task: str
    at: float | None = None
    """The sim time (default: the end of the run)."""


class Progresses(
    ExpectBase, tag="progresses", frozen=True, forbid_unknown_fields=True, kw_only=True
):
    """A truth value grows by at least ``by`` in every window of ``window`` sim seconds, from
    fault ``after`` (default: the start) to ``until`` (default: the end, or the mission's
    completion)."""

    key: str
    by: float
    window: Positive
    after: str = ""
    until: float | None = None


class Predicate(ExpectBase, tag="predicate", frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A check of the mission's own: ``function`` names one in the mission package's checks
    module (``returns_to_one_end``), or any ``module:function``. It is called with the run's
    data (a :class:`chaos.expectations.RunData`) and ``args``, and returns (passed,
    evidence dict)."""

    function: str
    args: dict[str, Scalar] = msgspec.field(default_factory=dict)


Expect = (
    MissionComplete
    | Takeover
    | Advances
    | Value
    | KeepsTask
    | NoDuplicate
    | RateRatio
    | OnTask
    | Progresses
    | Predicate
)


class Scenario(Strict, frozen=True, forbid_unknown_fields=True, kw_only=True):
    name: str
    mission: str
    duration: Positive
    description: str = ""
    seed: int | None = None
    time_scale: NonNegative = 0.0
    stop_on_complete: bool = False
    world: str = ""
    """A world (a shipped world's name, or a world file) instead of the mission's own: the
    same mission with another team, such as two robots where the mission's world has
    three."""
    knowledge: Literal["shipped", "none"] = "shipped"
    """The L-ALLIANCE knowledge the robots start with: what their mission package ships
    (its ``knowledge`` folder, when it has one), or none."""
    allocator: Literal["alliance", "auction", "central"] = "alliance"
    """Who decides which behavior set a robot runs: ALLIANCE, or a baseline to compare it
    against (``auction``: MURDOCH-style; ``central``: one dispatcher process, which a
    process fault may name as ``robot = "dispatcher"``)."""
    crashes: Literal["error", "expected"] = "error"
    """What an agent that crashes (an exception, a signal, an exit no fault caused) makes of
    the run: an ``error`` (the run ends there, verdict error), or ``expected`` (the run goes
    on, the robot stays down, and the expectations judge what the team did)."""
    faults: list[Fault] = msgspec.field(default_factory=list)
    expect: list[Expect] = msgspec.field(default_factory=list)


FAULT_KINDS = [t.__struct_config__.tag for t in Fault.__args__]
EXPECT_KINDS = [t.__struct_config__.tag for t in Expect.__args__]


def expand(sc: Scenario) -> Scenario:
    """Turn every repeated fault into its concrete faults ``<id>-1`` .. ``<id>-<count>``,
    drawn from a generator seeded by the scenario's seed and the fault's id; those drawn
    after the scenario's duration are left out (see :class:`Repeat`)."""
    if not any(f.repeat for f in sc.faults):
        return sc
    out: list[Fault] = []
    for f in sc.faults:
        r = f.repeat
        if r is None:
            out.append(f)
            continue
        rng = random.Random(f"{sc.seed or 0}/{f.id}")
        t = f.at if f.at is not None else 0.0
        for i in range(1, r.count + 1):
            if i > 1 or r.first == "after":
                t += max(0.0, rng.uniform(r.every - r.spread, r.every + r.spread))
            robot = rng.choice(r.robots) if r.robots else f.robot
            if round(t, 3) > sc.duration:
                break  # (later draws come later still)
            one = msgspec.structs.replace(
                f, id=f"{f.id}-{i}", at=round(t, 3), robot=robot, repeat=None
            )
            out.append(one)
            if r.recover_after is not None and round(t + r.recover_after, 3) <= sc.duration:
                out.append(recovery(one, round(t + r.recover_after, 3)))
    out.sort(key=lambda g: g.at if g.at is not None else -1.0)  # stable: file order on ties
    return msgspec.structs.replace(sc, faults=out)


RECOVERABLE = (Freeze, Kill, Seize, Stop, Transport, WorldChange)
ON_DISPATCHER = (Freeze, Kill, Stop, Thaw, Restart)
"""The faults that may act on the central dispatcher's process."""


def recovery(f: Fault, at: float) -> Fault:
    """The fault that undoes ``f`` at ``at``: a thaw, a restart or a heal."""
    rid = f"{f.id}-recover"
    match f:
        case Freeze():
            return Thaw(id=rid, at=at, robot=f.robot)
        case Kill() | Seize() | Stop():
            return Restart(id=rid, at=at, robot=f.robot)
        case Transport() | WorldChange():
            return Heal(id=rid, at=at, heals=[f.id])
    raise ValueError(f"a {f.kind} has no recovery")


def _check_kinds(data: dict[str, Any], source: str) -> None:
    """A clearer error than the union's for a kind that does not exist."""
    for table, kinds in (("faults", FAULT_KINDS), ("expect", EXPECT_KINDS)):
        items = data.get(table)
        if not isinstance(items, list):
            continue
        for i, item in enumerate(items):
            if isinstance(item, dict) and "kind" in item and item["kind"] not in kinds:
                raise ConfigError(
                    source,
                    f"{table}[{i}].kind",
                    f"one of {', '.join(map(str, kinds))}, not {item['kind']!r}",
                )


def scenario_from_data(
    data: dict[str, Any], source: str, mission: Mission | None = None
) -> Scenario:
    """Decode and check a scenario; with its ``mission``, also against that mission and its
    world (:func:`check_against`)."""
    _check_kinds(data, source)
    try:
        sc = msgspec.convert(data, Scenario)
    except msgspec.ValidationError as exc:
        raise field_error(source, exc) from None
    for i, f in enumerate(sc.faults):
        if f.repeat is not None and f.when is not None:
            raise ConfigError(
                source, f"faults[{i}].repeat", "a fault with 'at' (a repeat starts there)"
            )
        recovers = f.repeat is not None and f.repeat.recover_after is not None
        if recovers and not isinstance(f, RECOVERABLE):
            raise ConfigError(
                source,
                f"faults[{i}].repeat.recover_after",
                "a freeze, kill, seize, stop, transport or world fault (a "
                f"{f.kind} has no recovery)",
            )
        drawn = f.repeat is not None and f.repeat.robots
        if isinstance(f, PROCESS_FAULTS) and not f.robot and not drawn and not _by_trigger(f):
            raise ConfigError(source, f"faults[{i}].robot", f"the robot a {f.kind} acts on")
    if mission is not None:
        _check_schedule(sc, mission, source)
    sc = expand(sc)
    ids: set[str] = set()
    for i, f in enumerate(sc.faults):
        at = f"faults[{i}]"
        if f.id in ids:
            raise ConfigError(source, f"{at}.id", f"a unique id (duplicate {f.id!r})")
        ids.add(f.id)
        if (f.at is None) == (f.when is None):
            raise ConfigError(source, at, "exactly one of 'at' (sim seconds) or 'when' (a trigger)")
        if f.when is not None and (f.when.activated is None) == (f.when.reached is None):
            raise ConfigError(source, f"{at}.when", "exactly one of 'activated' or 'reached'")
        if isinstance(f, Heal):
            for h in f.heals:
                if h not in ids:
                    raise ConfigError(source, f"{at}.heals", f"ids of earlier faults, not {h!r}")
    for i, e in enumerate(sc.expect):
        if isinstance(e, Takeover | Advances | Progresses) and e.after and e.after not in ids:
            raise ConfigError(
                source, f"expect[{i}].after", f"the id of a fault {sorted(ids)}, not {e.after!r}"
            )
        if isinstance(e, Predicate) and not e.function.strip():
            raise ConfigError(source, f"expect[{i}].function", "a check's name")
    if mission is not None:
        check_against(sc, mission, source)
    return sc


def load_scenario(name_or_path: str, mission: Mission | None = None) -> Scenario:
    """A scenario file, or the name of one an installed mission ships; checked against
    ``mission`` when given (see :func:`load_checked` to load its own mission too)."""
    from alliance_net.missions import resolve

    path = resolve(name_or_path, "scenario")
    return scenario_from_data(load_toml(path, "scenario"), str(path), mission)


def load_checked(
    name_or_path: str, seed: int | None = None, allocator: str | None = None
) -> tuple[Scenario, Mission]:
    """A scenario and its mission, the scenario checked against the mission: every error
    comes before any process starts. ``seed`` replaces the scenario's own (its random
    schedules are drawn again from it), ``allocator`` its allocator."""
    from alliance_net.mission import load_mission_file
    from alliance_net.missions import resolve

    path = resolve(name_or_path, "scenario")
    data = load_toml(path, "scenario")
    if seed is not None:
        data = {**data, "seed": seed}
    if allocator is not None:
        data = {**data, "allocator": allocator}
    sc = scenario_from_data(data, str(path))
    try:
        mission = load_mission_file(sc.mission, sc.world or None)
    except ConfigError as exc:
        if exc.source.startswith("mission "):  # an unknown name: the scenario's field
            raise ConfigError(str(path), "mission", exc.expected) from None
        if sc.world and exc.source.startswith("world "):
            raise ConfigError(str(path), "world", exc.expected) from None
        raise
    return scenario_from_data(data, str(path), mission), mission


def check_against(sc: Scenario, mission: Mission, source: str) -> None:
    """Check a scenario against its mission and world before any process starts: every
    robot, body type, task, sensor and ground-truth key it names exists, every fault time
    lies within the duration, and no process fault acts on a robot the schedule shows cannot
    take it (a restart of a robot that is running, a replace by a robot already there)."""
    robots = set(mission.robots)
    tasks = set(mission.tasks())
    truth = mission.world.truth_keys()
    bodies = {r.body for r in mission.world.robots} | set(mission.world.body_types)

    def fail(field: str, expected: str) -> None:
        raise ConfigError(source, field, expected)

    def robot(field: str, name: str) -> None:
        if name not in robots:
            fail(field, f"a robot of mission {mission.name} {sorted(robots)}, not {name!r}")

    def task(field: str, name: str) -> None:
        if name not in tasks:
            fail(field, f"a task of mission {mission.name} {sorted(tasks)}, not {name!r}")

    def key(field: str, name: str) -> None:
        if name not in truth:
            fail(field, f"a ground-truth key of the world {sorted(truth)}, not {name!r}")

    for i, f in enumerate(sc.faults):
        at = f"faults[{i}]"
        if f.at is not None and f.at > sc.duration:
            fail(
                f"{at}.at",
                f"a time within the scenario's duration ({sc.duration:g} s), not {f.at:g}",
            )
        if f.when is not None:
            if f.when.after > sc.duration:
                fail(f"{at}.when.after", f"a time within the duration ({sc.duration:g} s)")
            if f.when.activated is not None:
                if f.when.activated.robot:
                    robot(f"{at}.when.activated.robot", f.when.activated.robot)
                task(f"{at}.when.activated.task", f.when.activated.task)
            if f.when.reached is not None:
                key(f"{at}.when.reached.key", f.when.reached.key)
        # a fault on the dispatcher does nothing under another allocator (none runs): the
        # same scenario compares every allocator
        on_dispatcher = f.robot == "dispatcher" and isinstance(f, ON_DISPATCHER)
        if not on_dispatcher and (
            (isinstance(f, PROCESS_FAULTS) and not _by_trigger(f)) or f.robot
        ):
            robot(f"{at}.robot", f.robot)
        if isinstance(f, Add):
            if f.robot in robots and not mission.world.robot(f.robot).spare:
                fail(f"{at}.robot", f"a spare robot of the world (spare = true), not {f.robot!r}")
            if f.when is not None and not f.robot:
                fail(f"{at}.robot", "the spare robot to add")
        if isinstance(f, Replace):
            robot(f"{at}.by", f.by)
        if isinstance(f, Transport):
            t = f.transport
            members = robots | set(FIXED_MEMBERS)
            for j, group in enumerate(t.groups):
                for m in group:
                    if m not in members:
                        fail(f"{at}.transport.groups[{j}]", f"robots or {FIXED_MEMBERS}, not {m!r}")
            for field, names in (("senders", t.scope.senders), ("receivers", t.scope.receivers)):
                for m in names:
                    if m not in members:
                        fail(
                            f"{at}.transport.scope.{field}", f"robots or {FIXED_MEMBERS}, not {m!r}"
                        )
        if isinstance(f, WorldChange):
            w = f.world
            objects = {o.name for o in mission.world.objects}
            if w.kind in OBJECT_FAULTS:
                if w.kind == "add_object":
                    if w.like not in objects:
                        fail(f"{at}.world.like", f"an object of the world {sorted(objects)}")
                    if not w.object or w.object in objects:
                        fail(f"{at}.world.object", "the name of a new object")
                    if w.position is None:
                        fail(f"{at}.world.position", "where the new object appears")
                elif w.object not in objects:
                    fail(f"{at}.world.object", f"an object of the world {sorted(objects)}")
            elif w.kind == "add_body":
                if w.robot not in robots and not w.body_type:
                    fail(f"{at}.world.body_type", "a body type for a robot the world lacks")
            elif w.robot or not _by_trigger(f):
                robot(f"{at}.world.robot", w.robot)
            if w.body_type and w.body_type not in bodies and w.body_type not in _builtin_bodies():
                fail(f"{at}.world.body_type", f"a body type {sorted(bodies)}, not {w.body_type!r}")
            if w.kind in ("sensor_off", "sensor_noise") and w.robot in robots:
                body = mission.world.body_type(mission.bodies[w.robot])
                sensors = body.sensor_names()
                if not any(n == w.sensor or n.startswith(w.sensor + ":") for n in sensors):
                    fail(f"{at}.world.sensor", f"a sensor of {body.name} {sorted(sensors)}")
    for i, e in enumerate(sc.expect):
        at = f"expect[{i}]"
        match e:
            case Takeover():
                task(f"{at}.task", e.task)
                if e.robot:
                    robot(f"{at}.robot", e.robot)
            case Advances() | Value() | Progresses():
                key(f"{at}.key", e.key)
            case KeepsTask():
                robot(f"{at}.robot", e.robot)
                for name in e.tasks:
                    task(f"{at}.tasks", name)
            case RateRatio() | OnTask():
                robot(f"{at}.robot", e.robot)
                task(f"{at}.task", e.task)
            case NoDuplicate():
                if e.task:
                    task(f"{at}.task", e.task)
            case Predicate():
                from chaos.expectations import find_check

                try:
                    find_check(e.function, mission.name)
                except LookupError as exc:
                    fail(f"{at}.function", str(exc))
            case MissionComplete():
                pass


def _by_trigger(f: Fault) -> bool:
    """Whether the fault takes its robot from its trigger (whichever robot activated the
    task), naming none itself."""
    trig = f.when
    return (
        not f.robot and trig is not None and trig.activated is not None and not trig.activated.robot
    )


def _builtin_bodies() -> set[str]:
    from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES

    return set(BUILTIN_BODY_TYPES)


def _check_schedule(sc: Scenario, mission: Mission, source: str) -> None:
    """Follow which agents run, by the faults at a fixed time (not the random repeats,
    whose robots are drawn): a restart of a robot whose agent runs, or a replace by a robot
    already in play, is refused here rather than found out in the middle of a run."""
    running = set(mission.starting_robots)
    drawn = {  # robots a random repeat may hit: their state is not known here
        r
        for f in sc.faults
        if f.repeat is not None and isinstance(f, PROCESS_FAULTS)
        for r in (*f.repeat.robots, f.robot, getattr(f, "by", ""))
    }
    timed = sorted(
        (
            (f.at, i, f)
            for i, f in enumerate(sc.faults)
            if f.at is not None and f.repeat is None and f.robot in mission.bodies
        ),
        key=lambda x: (x[0], x[1]),
    )
    for _t, i, f in timed:
        at = f"faults[{i}]"
        match f:
            case Restart():
                if f.robot in running and f.robot not in drawn:
                    raise ConfigError(
                        source,
                        f"{at}.robot",
                        f"a robot whose agent is not running at {f.at:g} s "
                        f"({f.robot!r} is: kill or seize it first)",
                    )
                running.add(f.robot)
            case Kill() | Seize() | Stop():
                running.discard(f.robot)
            case Add():
                if f.robot in running and f.robot not in drawn:
                    raise ConfigError(
                        source, f"{at}.robot", f"a spare not in play at {f.at:g} s, not {f.robot!r}"
                    )
                running.add(f.robot)
            case Replace():
                if f.by in running and f.by not in drawn:
                    raise ConfigError(
                        source, f"{at}.by", f"a spare not in play at {f.at:g} s, not {f.by!r}"
                    )
                running.discard(f.robot)
                running.add(f.by)
            case _:
                pass
