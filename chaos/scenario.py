"""A fault-injection scenario: a mission, a timeline of faults, and what must then hold.

A TOML file (shipped ones are found by name) decoded by msgspec; errors name the file,
the field and what was expected. Times are sim seconds. A fault happens ``at`` a time,
or ``when`` a trigger fires: a robot activates a task, or a ground-truth value reaches a
level.
"""

from __future__ import annotations

import random
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec

from alliance_net.errors import ConfigError, field_error, load_toml
from alliance_net.messages import FaultKind, Scope, WorldFaultKind

NonNegative = Annotated[float, msgspec.Meta(ge=0.0)]
Positive = Annotated[float, msgspec.Meta(gt=0.0)]


class Strict(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    pass


class Activated(Strict, frozen=True, forbid_unknown_fields=True):
    robot: str
    task: str


class Reached(Strict, frozen=True, forbid_unknown_fields=True):
    key: str
    at_least: float


class Trigger(Strict, frozen=True, forbid_unknown_fields=True):
    activated: Activated | None = None
    reached: Reached | None = None
    after: NonNegative = 0.0
    """Only from this sim time on."""


class Transport(Strict, frozen=True, forbid_unknown_fields=True):
    kind: FaultKind
    scope: Scope = msgspec.field(default_factory=Scope)
    probability: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0
    burst: Annotated[float, msgspec.Meta(ge=0.0, lt=1.0)] = 0.0
    delay: NonNegative = 0.0
    jitter: NonNegative = 0.0
    groups: list[list[str]] = msgspec.field(default_factory=list)


class World(Strict, frozen=True, forbid_unknown_fields=True):
    kind: WorldFaultKind
    robot: str
    sensor: str = ""
    amount: float = 0.0
    body_type: str = ""
    position: tuple[float, float] | None = None
    heading: float = 0.0


class Repeat(Strict, frozen=True, forbid_unknown_fields=True):
    """A seeded random schedule: the fault again every ``every`` ± ``spread`` sim seconds,
    ``count`` times in all, on a robot drawn from ``robots`` each time (when given)."""

    every: Positive
    spread: NonNegative = 0.0
    count: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 1
    robots: list[str] = msgspec.field(default_factory=list)


class Fault(Strict, frozen=True, forbid_unknown_fields=True):
    id: Annotated[str, msgspec.Meta(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")]
    kind: Literal[
        "kill",
        "seize",
        "restart",
        "replace",
        "freeze",
        "thaw",
        "stop",
        "transport",
        "world",
        "heal",
    ]
    at: NonNegative | None = None
    when: Trigger | None = None
    robot: str = ""
    transport: Transport | None = None
    world: World | None = None
    by: str = ""
    """replace: the spare robot that takes ``robot``'s place."""
    repeat: Repeat | None = None
    heals: list[str] = msgspec.field(default_factory=list)
    """heal: the ids of earlier faults to undo (transport and world faults, freezes)."""


class Expect(Strict, frozen=True, forbid_unknown_fields=True):
    kind: Literal[
        "mission_complete",
        "takeover",
        "advances",
        "value",
        "keeps_task",
        "no_duplicate",
        "rate_ratio",
        "on_task",
        "predicate",
    ]
    name: str = ""
    within: Positive | None = None
    after: str = ""
    """takeover, advances: the id of the fault the time counts from."""
    task: str = ""
    robot: str = ""
    key: str = ""
    by: float = 0.0
    min: float | None = None
    max: float | None = None
    of: Literal["end", "max_abs", "min", "max"] = "end"
    until: float | None = None
    """value: only the reports up to this sim time."""
    at: float | None = None
    """on_task: the sim time (default: the end of the run)."""
    function: str = ""
    """predicate: ``module:function`` called with the run's data (a
    :class:`chaos.expectations.RunData`); it returns (passed, evidence dict)."""
    longer_than: NonNegative = 0.0
    tasks: list[str] = msgspec.field(default_factory=list)
    before: tuple[float, float] | None = None
    """rate_ratio: the window (sim s) of the reference rate."""
    during: tuple[float, float] | None = None
    """rate_ratio: the window compared with it; passes when rate(during)/rate(before) <= max."""


class Scenario(Strict, frozen=True, forbid_unknown_fields=True):
    name: str
    mission: str
    duration: Positive
    description: str = ""
    seed: int | None = None
    time_scale: NonNegative = 0.0
    stop_on_complete: bool = False
    faults: list[Fault] = msgspec.field(default_factory=list)
    expect: list[Expect] = msgspec.field(default_factory=list)


def expand(sc: Scenario) -> Scenario:
    """Turn every repeated fault into its concrete faults ``<id>-1`` .. ``<id>-<count>``,
    drawn from a generator seeded by the scenario's seed and the fault's id."""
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
            t += max(0.0, rng.uniform(r.every - r.spread, r.every + r.spread))
            robot = rng.choice(r.robots) if r.robots else f.robot
            out.append(
                msgspec.structs.replace(
                    f, id=f"{f.id}-{i}", at=round(t, 3), robot=robot, repeat=None
                )
            )
    return msgspec.structs.replace(sc, faults=out)


def scenario_from_data(data: dict[str, Any], source: str) -> Scenario:
    try:
        sc = msgspec.convert(data, Scenario)
    except msgspec.ValidationError as exc:
        raise field_error(source, exc) from None
    for i, f in enumerate(sc.faults):
        if f.repeat is not None and f.when is not None:
            raise ConfigError(
                source, f"faults[{i}].repeat", "a fault with 'at' (a repeat starts there)"
            )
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
        needs = {"transport": f.transport, "world": f.world}
        if f.kind in needs and needs[f.kind] is None:
            raise ConfigError(source, f"{at}.{f.kind}", f"the {f.kind} fault's description")
        if f.kind == "replace" and not f.by:
            raise ConfigError(source, f"{at}.by", "the spare robot that takes the place")
        if (
            f.kind in ("kill", "seize", "restart", "replace", "freeze", "thaw", "stop")
            and not f.robot
        ):
            raise ConfigError(source, f"{at}.robot", f"the robot a {f.kind} acts on")
        if f.kind == "heal":
            for h in f.heals:
                if h not in ids:
                    raise ConfigError(source, f"{at}.heals", f"ids of earlier faults, not {h!r}")
    for i, e in enumerate(sc.expect):
        at = f"expect[{i}]"
        if e.after and e.after not in ids:
            raise ConfigError(source, f"{at}.after", f"the id of a fault {sorted(ids)}")
        if e.kind in ("takeover", "advances") and not e.after:
            raise ConfigError(source, f"{at}.after", "the id of the fault the time counts from")
        if e.kind in ("takeover", "advances") and e.within is None:
            raise ConfigError(source, f"{at}.within", "a time limit (sim seconds)")
        if e.kind == "predicate" and ":" not in e.function:
            raise ConfigError(
                source, f"{at}.function", "module:function, such as mypkg.checks:fair"
            )
        if e.kind == "on_task" and not (e.robot and e.task):
            raise ConfigError(source, at, "a robot and a task")
        if e.kind in ("value", "advances") and not e.key:
            raise ConfigError(source, f"{at}.key", "a ground-truth key such as box.displacement")
    return sc


def load_scenario(name_or_path: str) -> Scenario:
    """A scenario file, or the name of a shipped scenario."""
    if name_or_path.endswith(".toml") or Path(name_or_path).exists():
        p = Path(name_or_path)
        data = load_toml(p, "scenario")
        return scenario_from_data(data, str(p))
    here = resources.files("chaos").joinpath("scenarios")
    ref = here.joinpath(f"{name_or_path}.toml")
    if not ref.is_file():
        shipped = sorted(
            p.name.removesuffix(".toml") for p in here.iterdir() if p.name.endswith(".toml")
        )
        raise ConfigError(
            f"scenario {name_or_path!r}", "$", f"one of the shipped scenarios {shipped}"
        )
    return scenario_from_data(
        tomllib.loads(ref.read_text(encoding="utf-8")), f"chaos/scenarios/{name_or_path}.toml"
    )
