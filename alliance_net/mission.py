"""A mission file: the world it runs in, and the ALLIANCE design of each robot type.

For every body type of the world, the mission names its behavior sets (a registered
behavior, the task it serves, its motivational parameters, and per-teammate-type
overrides of δ_slow and φ), its always-on competences, ρ and τ. Per robot it may give
arguments (such as where it starts its work). :meth:`Mission.robot_params` turns
this into the validated :class:`~alliance_net.core.params.RobotParams` of one robot.

Each thing is said once:

- ``[robot_types.T.defaults]`` holds behavior-set parameters shared by every set of type
  T (any field of a behavior set but ``name``, ``task`` and ``behavior``); a set's own
  value wins, and its ``args`` are merged over the defaults' ``args``.
- A rate may be written as the waiting time a user thinks in: ``wait_fast = 1.0`` is
  ``delta_fast = θ / 1.0``, ``wait_slow`` is θ/δ_slow, and ``wait_slow_by_type`` and
  ``wait_slow_by_set`` likewise. A set gives one of the two forms, never both.
- "Never" is ``inf`` (TOML's infinity): a ``wait_slow`` (never take over a task a
  teammate works on), a ``phi`` (never lose patience with a teammate), a ``psi`` (never
  give the task up to a teammate) or a ``lambda`` (never give up for want of progress).
  It stands for :data:`NEVER` sim seconds inside (finite, so every rate stays a number).
- ``args`` values may be any TOML value: numbers, strings, booleans, lists (a point is
  ``[x, y]``) and tables. The behaviors that take them say their types
  (:mod:`robot_agent.arguments`).

This module reads and checks the file; which behaviors and competences exist is the
robot agent's business (:mod:`robot_agent.mission` checks those names).
"""

from __future__ import annotations

from typing import Annotated, Any

import msgspec

from alliance_net.core.auction import AuctionParams
from alliance_net.core.central import CentralParams
from alliance_net.core.learning import LearningParams
from alliance_net.core.params import (
    BehaviorSetParams,
    Extensions,
    RobotParams,
    TeammateParams,
    validate,
)
from alliance_net.errors import ConfigError, field_error, load_toml
from alliance_net.worlds.spec import WorldSpec, find_world

Positive = Annotated[float, msgspec.Meta(gt=0.0)]
Scalar = str | int | float | bool
NEVER = 1e9
"""Sim seconds that stand for "never" (``inf`` in a mission file): about 32 years."""


def finite(seconds: float) -> float:
    """A time of a mission file, ``inf`` ("never") as :data:`NEVER`."""
    return min(float(seconds), NEVER)


class SetFields(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """The parameters of a behavior set that a type's ``defaults`` may also give."""

    delta_fast: Positive | None = None
    wait_fast: Positive | None = None
    """θ/δ_fast: how long the set waits to activate when nobody works on its task (s)."""
    delta_slow: Positive | None = None
    wait_slow: Positive | None = None
    """θ/δ_slow: how long it waits while a teammate works on its task (s)."""
    phi: Positive | None = None
    psi: Positive | None = None
    lambda_: Positive | None = msgspec.field(default=None, name="lambda")
    args: dict[str, Any] = msgspec.field(default_factory=dict)
    slow_by_type: dict[str, Positive] = msgspec.field(default_factory=dict)
    """δ_slow toward teammates of a body type (lower toward a weaker type, say)."""
    wait_slow_by_type: dict[str, Positive] = msgspec.field(default_factory=dict)
    phi_by_type: dict[str, Positive] = msgspec.field(default_factory=dict)
    slow_by_set: dict[str, Positive] = msgspec.field(default_factory=dict)
    """δ_slow toward a teammate working on the task through the named behavior set (one
    that must first cross to the task may be given longer); before ``slow_by_type``."""
    wait_slow_by_set: dict[str, Positive] = msgspec.field(default_factory=dict)
    phi_by_set: dict[str, Positive] = msgspec.field(default_factory=dict)


class SetSpec(SetFields, frozen=True, forbid_unknown_fields=True, kw_only=True):
    name: str
    task: str
    """May use the robot's arguments (its ``robot_args`` over the type's
    ``defaults.args``): ``clean-{side}``."""
    behavior: str


class TypeSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    rho: Positive
    tau: Positive
    behavior_sets: list[SetSpec]
    competences: list[str] = msgspec.field(default_factory=lambda: ["avoid-obstacles"])
    defaults: SetFields = msgspec.field(default_factory=SetFields)


class LearningSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    apply: bool = False
    """Use the learned parameters (L-ALLIANCE); off: only observe and save knowledge."""
    params: LearningParams = msgspec.field(default_factory=LearningParams)
    save_every: Positive = 10.0
    """Sim seconds between saves of the learned knowledge."""


class AllocationSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The baseline allocators' parameters (``[allocation]``): used only when a run picks
    one of them instead of ALLIANCE (``--allocator``, a scenario's ``allocator``)."""

    auction: AuctionParams = msgspec.field(default_factory=AuctionParams)
    central: CentralParams = msgspec.field(default_factory=CentralParams)


class MissionSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    name: str
    world: str
    """A shipped world's name or a world file."""
    theta: Positive
    robot_types: dict[str, Any]
    """Body type → :class:`TypeSpec` (decoded one by one, so errors can name the type)."""
    robot_args: dict[str, dict[str, Any]] = msgspec.field(default_factory=dict)
    extensions: Extensions = msgspec.field(default_factory=Extensions)
    learning: LearningSpec = msgspec.field(default_factory=LearningSpec)
    open_team: bool = False
    """Whether a robot the world does not name may join as a teammate (its broadcasts heard
    and acted on). Off: broadcasts in the name of an unknown robot are counted and dropped."""
    silence_timeout: Positive = 1.0
    """Wall seconds without a sensor frame after which an agent stops its body and waits."""
    event_copies: Annotated[int, msgspec.Meta(ge=1, le=10)] = 1
    """How many times each mission event is sent (the same message again), so that one lost
    message does not lose the event; receivers keep the first copy that arrives."""
    event_spacing: Positive = 0.5
    """Sim seconds between two copies of a mission event."""
    allocation: AllocationSpec = msgspec.field(default_factory=AllocationSpec)


class ResolvedSet(msgspec.Struct, frozen=True):
    """One behavior set with its defaults applied and every rate a rate."""

    name: str
    task: str
    behavior: str
    delta_fast: float
    delta_slow: float
    phi: float
    psi: float
    lambda_: float
    args: dict[str, Any]
    slow_by_type: dict[str, float]
    phi_by_type: dict[str, float]
    slow_by_set: dict[str, float]
    phi_by_set: dict[str, float]


def type_field(body: str) -> str:
    """How a user writes a robot type's table in the file: ``robot_types."Nomad-200"``."""
    plain = body.replace("_", "a").isalnum() and body.isascii()
    return f"robot_types.{body}" if plain else f'robot_types."{body}"'


def _resolve(t: TypeSpec, s: SetSpec, theta: float, source: str, at: str) -> ResolvedSet:
    d = t.defaults

    def pick(rate: str, wait: str | None) -> float:
        own_rate, own_wait = getattr(s, rate), getattr(s, wait) if wait else None
        if own_rate is not None and own_wait is not None:
            raise ConfigError(source, f"{at}.{wait}", f"either {rate} or {wait}, not both")
        if own_rate is not None:
            return float(own_rate) if wait else finite(own_rate)
        if own_wait is not None:
            return theta / finite(own_wait)
        def_rate, def_wait = getattr(d, rate), getattr(d, wait) if wait else None
        if def_rate is not None:
            return float(def_rate) if wait else finite(def_rate)
        if def_wait is not None:
            return theta / finite(def_wait)
        name = "lambda" if rate == "lambda_" else rate
        alt = f" (or {wait})" if wait else ""
        raise ConfigError(source, f"{at}.{name}", f"a value{alt}, here or in the type's defaults")

    def table(rates: str, waits: str | None) -> dict[str, float]:
        value = float if waits else finite  # (a table of φ holds times)
        out = {k: value(v) for k, v in getattr(d, rates).items()}
        if waits:
            out.update({k: theta / finite(v) for k, v in getattr(d, waits).items()})
        out.update({k: value(v) for k, v in getattr(s, rates).items()})
        if waits:
            out.update({k: theta / finite(v) for k, v in getattr(s, waits).items()})
        return out

    return ResolvedSet(
        name=s.name,
        task=s.task,
        behavior=s.behavior,
        delta_fast=pick("delta_fast", "wait_fast"),
        delta_slow=pick("delta_slow", "wait_slow"),
        phi=pick("phi", None),
        psi=pick("psi", None),
        lambda_=pick("lambda_", None),
        args={**d.args, **s.args},
        slow_by_type=table("slow_by_type", "wait_slow_by_type"),
        phi_by_type=table("phi_by_type", None),
        slow_by_set=table("slow_by_set", "wait_slow_by_set"),
        phi_by_set=table("phi_by_set", None),
    )


class Mission:
    """A decoded mission with its world."""

    def __init__(
        self,
        spec: MissionSpec,
        types: dict[str, TypeSpec],
        sets: dict[str, list[ResolvedSet]],
        world: WorldSpec,
        source: str,
    ) -> None:
        self.spec = spec
        self.types = types
        self.sets = sets
        """Body type → its behavior sets, resolved."""
        self.world = world
        self.source = source
        self.bodies = {r.id: r.body for r in world.robots}

    @property
    def name(self) -> str:
        return self.spec.name

    def with_formulas(self, formulas: str) -> Mission:
        """The mission with L-ALLIANCE's δ_fast formulas chosen: ``paper`` (section 5 as
        written), ``strict`` (the strict-category reading) or ``mission`` (as its file says)."""
        if formulas == "mission":
            return self
        if formulas not in ("paper", "strict"):
            raise ValueError(f"formulas: expected mission, paper or strict, not {formulas!r}")
        learning = self.spec.learning
        params = msgspec.structs.replace(learning.params, strict_categories=formulas == "strict")
        spec = msgspec.structs.replace(
            self.spec, learning=msgspec.structs.replace(learning, params=params)
        )
        return Mission(spec, self.types, self.sets, self.world, self.source)

    @property
    def robots(self) -> list[str]:
        """Every robot of the world, spares included."""
        return [r.id for r in self.world.robots]

    @property
    def starting_robots(self) -> list[str]:
        return [r.id for r in self.world.robots if not r.spare]

    def args(self, robot: str) -> dict[str, Any]:
        """The robot's own ``robot_args``."""
        return dict(self.spec.robot_args.get(robot, {}))

    def type_of(self, robot: str) -> TypeSpec:
        return self.types[self.bodies[robot]]

    def sets_of(self, robot: str) -> list[ResolvedSet]:
        return self.sets[self.bodies[robot]]

    def tasks(self) -> list[str]:
        out: list[str] = []
        for robot in self.robots:
            for s in self.sets_of(robot):
                task = self.task_of(s, robot)
                if task not in out:
                    out.append(task)
        return out

    def task_of(self, s: ResolvedSet, robot: str) -> str:
        try:
            return s.task.format_map({**self.type_of(robot).defaults.args, **self.args(robot)})
        except KeyError as exc:
            raise ConfigError(
                self.source, f"robot_args.{robot}", f"a value for {exc} (used by task {s.task!r})"
            ) from None

    def set_args(self, s: ResolvedSet, robot: str) -> dict[str, Any]:
        """A set's arguments as one dict, the deprecated untyped form: the robot's id, its
        ``robot_args``, then the set's own ``args`` over the type's ``defaults.args``."""
        return {"robot": robot, **self.args(robot), **s.args}

    def check_robot(self, robot: str, field: str = "robot") -> None:
        if robot not in self.bodies:
            raise ConfigError(
                self.source, field, f"one of the world's robots {self.robots}, not {robot!r}"
            )

    def robot_params(self, robot: str) -> RobotParams:
        self.check_robot(robot)
        t = self.type_of(robot)
        mates = [r for r in self.robots if r != robot]
        sets = []
        for s in self.sets_of(robot):
            overrides = {}
            for mate in mates:
                body = self.bodies[mate]
                slow = s.slow_by_type.get(body)
                phi = s.phi_by_type.get(body)
                if slow is not None or phi is not None:
                    overrides[mate] = TeammateParams(phi=phi, delta_slow=slow)
            sets.append(
                BehaviorSetParams(
                    name=s.name,
                    task=self.task_of(s, robot),
                    delta_fast=s.delta_fast,
                    delta_slow=s.delta_slow,
                    phi=s.phi,
                    psi=s.psi,
                    lambda_=s.lambda_,
                    teammates=overrides,
                    claims_via={
                        name: TeammateParams(
                            phi=s.phi_by_set.get(name), delta_slow=s.slow_by_set.get(name)
                        )
                        for name in sorted({*s.slow_by_set, *s.phi_by_set})
                    },
                )
            )
        params = RobotParams(
            robot=robot,
            theta=self.spec.theta,
            rho=t.rho,
            tau=t.tau,
            tasks=self.tasks(),
            teammates=mates,
            behavior_sets=sets,
            extensions=self.spec.extensions,
        )
        return validate(params, self.source)


def mission_from_data(data: dict[str, Any], source: str) -> Mission:
    try:
        spec = msgspec.convert(data, MissionSpec)
    except msgspec.ValidationError as exc:
        raise field_error(source, exc) from None
    types: dict[str, TypeSpec] = {}
    sets: dict[str, list[ResolvedSet]] = {}
    for tname, raw in spec.robot_types.items():
        where = type_field(tname)
        try:
            t = msgspec.convert(raw, TypeSpec)
        except msgspec.ValidationError as exc:
            err = field_error(source, exc)
            inner = "" if err.field == "$" else f".{err.field}"
            raise ConfigError(source, f"{where}{inner}", err.expected) from None
        types[tname] = t
        sets[tname] = [
            _resolve(t, s, spec.theta, source, f"{where}.behavior_sets[{i}]")
            for i, s in enumerate(t.behavior_sets)
        ]
    world = find_world(spec.world)
    bodies = {r.body for r in world.robots}
    for body in sorted(bodies):
        if body not in types:
            raise ConfigError(
                source, "robot_types", f"an entry for body type {body!r} of the world"
            )
    set_names = {s.name for ss in sets.values() for s in ss}
    for tname, ss in sets.items():
        for i, s in enumerate(ss):
            at = f"{type_field(tname)}.behavior_sets[{i}]"
            for field, names, known in (
                ("slow_by_type", s.slow_by_type, bodies),
                ("phi_by_type", s.phi_by_type, bodies),
                ("slow_by_set", s.slow_by_set, set_names),
                ("phi_by_set", s.phi_by_set, set_names),
            ):
                for name in names:
                    if name not in known:
                        raise ConfigError(
                            source, f"{at}.{field}", f"one of {sorted(known)}, not {name!r}"
                        )
    robots = {r.id for r in world.robots}
    for robot in spec.robot_args:
        if robot not in robots:
            raise ConfigError(
                source, f"robot_args.{robot}", f"a robot of the world {sorted(robots)}"
            )
    mission = Mission(spec, types, sets, world, source)
    for robot in mission.robots:
        mission.robot_params(robot)  # every robot's parameters must validate
    return mission


def load_mission_file(name_or_path: str, world: str | None = None) -> Mission:
    """A mission file, or the name of an installed mission (by its package name), read and
    checked as a file (the behaviors it names are checked by :mod:`robot_agent.mission`).
    ``world`` (a world's name or file) replaces the one the file names: the same mission
    with another team or arena."""
    from alliance_net.missions import resolve

    path = resolve(name_or_path, "mission")
    data = load_toml(path, "mission")
    if world:
        data = {**data, "world": world}
    return mission_from_data(data, str(path))
