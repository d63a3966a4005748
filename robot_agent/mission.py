"""A mission file: the world it runs in, and the ALLIANCE design of each robot type.

For every body type of the world, the mission names its behavior sets (a registered
behavior, the task it serves, its motivational parameters, and per-teammate-type
overrides of δ_slow and φ), its always-on competences, ρ and τ. Per robot it may give
arguments (such as which end of the box it starts at). :func:`robot_params` turns this
into the validated :class:`~alliance_net.core.params.RobotParams` of one robot.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import msgspec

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
from robot_agent.behavior import BEHAVIORS, COMPETENCES

Positive = Annotated[float, msgspec.Meta(gt=0.0)]
Scalar = str | int | float | bool


class SetSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    name: str
    task: str
    """May use the robot's arguments: ``push-{end}``."""
    behavior: str
    delta_fast: Positive
    delta_slow: Positive
    phi: Positive
    psi: Positive
    lambda_: Positive = msgspec.field(name="lambda")
    args: dict[str, Scalar] = msgspec.field(default_factory=dict)
    slow_by_type: dict[str, Positive] = msgspec.field(default_factory=dict)
    """δ_slow toward teammates of a body type (e.g. lower toward Genghis-II)."""
    phi_by_type: dict[str, Positive] = msgspec.field(default_factory=dict)
    slow_by_set: dict[str, Positive] = msgspec.field(default_factory=dict)
    """δ_slow toward a teammate working on the task through the named behavior set (one
    that must first cross to the task may be given longer); before ``slow_by_type``."""
    phi_by_set: dict[str, Positive] = msgspec.field(default_factory=dict)


class TypeSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    rho: Positive
    tau: Positive
    behavior_sets: list[SetSpec]
    competences: list[str] = msgspec.field(default_factory=lambda: ["avoid-obstacles"])


class LearningSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    apply: bool = False
    """Use the learned parameters (L-ALLIANCE); off: only observe and save knowledge."""
    params: LearningParams = msgspec.field(default_factory=LearningParams)
    save_every: Positive = 10.0
    """Sim seconds between saves of the learned knowledge."""


class MissionSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    name: str
    world: str
    """A shipped world's name or a world file."""
    theta: Positive
    robot_types: dict[str, TypeSpec]
    robot_args: dict[str, dict[str, Scalar]] = msgspec.field(default_factory=dict)
    extensions: Extensions = msgspec.field(default_factory=Extensions)
    learning: LearningSpec = msgspec.field(default_factory=LearningSpec)
    silence_timeout: Positive = 1.0
    """Wall seconds without a sensor frame after which an agent stops its body and waits."""
    event_copies: Annotated[int, msgspec.Meta(ge=1, le=10)] = 1
    """How many times each mission event is sent (the same message again), so that one lost
    message does not lose the event; receivers keep the first copy that arrives."""
    event_spacing: Positive = 0.5
    """Sim seconds between two copies of a mission event."""


class Mission:
    """A decoded mission with its world."""

    def __init__(self, spec: MissionSpec, world: WorldSpec, source: str) -> None:
        self.spec = spec
        self.world = world
        self.source = source
        self.bodies = {r.id: r.body for r in world.robots}

    @property
    def robots(self) -> list[str]:
        """Every robot of the world, spares included."""
        return [r.id for r in self.world.robots]

    @property
    def starting_robots(self) -> list[str]:
        return [r.id for r in self.world.robots if not r.spare]

    def args(self, robot: str) -> dict[str, Scalar]:
        return dict(self.spec.robot_args.get(robot, {}))

    def type_of(self, robot: str) -> TypeSpec:
        return self.spec.robot_types[self.bodies[robot]]

    def tasks(self) -> list[str]:
        out: list[str] = []
        for robot in self.robots:
            for s in self.type_of(robot).behavior_sets:
                task = self._task(s, robot)
                if task not in out:
                    out.append(task)
        return out

    def _task(self, s: SetSpec, robot: str) -> str:
        try:
            return s.task.format(**self.args(robot))
        except KeyError as exc:
            raise ConfigError(
                self.source, f"robot_args.{robot}", f"a value for {exc} (used by task {s.task!r})"
            ) from None

    def set_args(self, s: SetSpec, robot: str) -> dict[str, Any]:
        return {"robot": robot, **self.args(robot), **s.args}

    def robot_params(self, robot: str) -> RobotParams:
        if robot not in self.bodies:
            raise ConfigError(
                self.source, "robot", f"one of the world's robots {self.robots}, not {robot!r}"
            )
        t = self.type_of(robot)
        mates = [r for r in self.robots if r != robot]
        sets = []
        for s in t.behavior_sets:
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
                    task=self._task(s, robot),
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
                        for name in {*s.slow_by_set, *s.phi_by_set}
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
    world = find_world(spec.world)
    bodies = {r.body for r in world.robots}
    for body in sorted(bodies):
        if body not in spec.robot_types:
            raise ConfigError(
                source, "robot_types", f"an entry for body type {body!r} of the world"
            )
    for tname, t in spec.robot_types.items():
        for i, s in enumerate(t.behavior_sets):
            at = f"robot_types.{tname}.behavior_sets[{i}]"
            if s.behavior not in BEHAVIORS:
                raise ConfigError(
                    source, f"{at}.behavior", f"one of {sorted(BEHAVIORS)}, not {s.behavior!r}"
                )
            for btype in (*s.slow_by_type, *s.phi_by_type):
                if btype not in bodies:
                    raise ConfigError(
                        source, f"{at}.slow_by_type", f"a body type of the world {sorted(bodies)}"
                    )
        set_names = {s.name for t2 in spec.robot_types.values() for s in t2.behavior_sets}
        for i, s in enumerate(t.behavior_sets):
            for field, names in (("slow_by_set", s.slow_by_set), ("phi_by_set", s.phi_by_set)):
                for name in names:
                    if name not in set_names:
                        raise ConfigError(
                            source,
                            f"robot_types.{tname}.behavior_sets[{i}].{field}",
                            f"a behavior set of the mission {sorted(set_names)}, not {name!r}",
                        )
        for i, c in enumerate(t.competences):
            if c not in COMPETENCES:
                raise ConfigError(
                    source, f"robot_types.{tname}.competences[{i}]", f"one of {sorted(COMPETENCES)}"
                )
    for robot in spec.robot_args:
        if robot not in {r.id for r in world.robots}:
            raise ConfigError(source, f"robot_args.{robot}", "a robot of the world")
    mission = Mission(spec, world, source)
    for robot in mission.robots:
        mission.robot_params(robot)  # every robot's parameters must validate
    return mission


def load_mission(name_or_path: str) -> Mission:
    """A mission file, or the name of a shipped mission (``box_pushing``)."""
    import robot_agent.boxpush  # noqa: F401 - registers the box pushing behaviors

    if name_or_path.endswith(".toml") or Path(name_or_path).exists():
        p = Path(name_or_path)
        data = load_toml(p, "mission")
        return mission_from_data(data, str(p))
    ref = resources.files("robot_agent").joinpath("missions", f"{name_or_path}.toml")
    if not ref.is_file():
        shipped = sorted(
            p.name.removesuffix(".toml")
            for p in resources.files("robot_agent").joinpath("missions").iterdir()
            if p.name.endswith(".toml")
        )
        raise ConfigError(
            f"mission {name_or_path!r}", "$", f"one of the shipped missions {shipped}"
        )
    data = tomllib.loads(ref.read_text(encoding="utf-8"))
    return mission_from_data(data, f"robot_agent/missions/{name_or_path}.toml")
