"""Parameters of ALLIANCE motivational behaviors (docs/model.md section 2).

Every rate is per second of (simulated) time and every duration is in seconds.
Values are msgspec Structs; :func:`robot_params` decodes and validates them from
plain data (a TOML table, a dict), and :func:`validate` checks Structs built in code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any

import msgspec

from alliance_net.errors import ConfigError, field_error

Positive = Annotated[float, msgspec.Meta(gt=0.0)]
Name = Annotated[str, msgspec.Meta(min_length=1)]


class TeammateParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How one behavior set of r_i treats a particular teammate r_k.

    Unset fields fall back to the behavior set's defaults.
    """

    phi: Positive | None = None
    """φ_ij(k): how long r_k's claim on the task may slow r_i's impatience (s)."""
    delta_slow: Positive | None = None
    """δ_slow_ij(k): impatience rate while r_k works on the task (motivation/s)."""


class BehaviorSetParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The motivational behavior of one behavior set a_ij of robot r_i."""

    name: Name
    task: Name
    """h_i(a_ij): the mission task this behavior set works on."""
    delta_fast: Positive
    """δ_fast_ij: impatience rate when no teammate works on the task."""
    delta_slow: Positive
    """δ_slow_ij(k) for any teammate without an entry in ``teammates``."""
    phi: Positive
    """φ_ij(k) for any teammate without an entry in ``teammates``."""
    psi: Positive
    """ψ_ij: time active before yielding to a teammate on the same task."""
    lambda_: Positive = msgspec.field(name="lambda")
    """λ_ij: time active before giving up regardless."""
    teammates: dict[str, TeammateParams] = msgspec.field(default_factory=dict)
    claims_via: dict[str, TeammateParams] = msgspec.field(default_factory=dict)
    """φ and δ_slow toward a teammate whose broadcast says it works on the task through
    the named behavior set (δ_slow_ij(k, t) depends on what r_k is doing at t: a teammate
    that must first cross the room to the task is given longer). Before ``teammates``."""

    def phi_for(self, teammate: str, via: str | None = None) -> float:
        for entry in (self.claims_via.get(via or ""), self.teammates.get(teammate)):
            if entry is not None and entry.phi is not None:
                return entry.phi
        return self.phi

    def delta_slow_for(self, teammate: str, via: str | None = None) -> float:
        for entry in (self.claims_via.get(via or ""), self.teammates.get(teammate)):
            if entry is not None and entry.delta_slow is not None:
                return entry.delta_slow
        return self.delta_slow


class Extensions(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Behavior beyond the papers (docs/model.md R4, R5). Off means the paper's behavior."""

    tie_break: bool = False
    """R4: when two robots activate the same task at about the same time (within two
    broadcast periods, 2/ρ_i, of each other), the one that activated later yields at once
    (equal activation times: the larger robot id yields, or see ``tie_draw``) instead of
    waiting for ψ. Only a claim heard within the last 3/ρ_i counts as held (not one
    remembered from a teammate that has gone silent). A claim made well before or after
    one's own is left to ψ, as in the paper: a robot that takes up a task a teammate
    started long ago does not yield at once."""
    tie_draw: bool = False
    """R4 on an exact tie (equal activation times): all but the winner of a draw on the task
    and the instant yield, instead of all but the smallest robot id, so that no robot loses
    every such race (a restarted robot lost eight in a row and never worked again). Off,
    the smallest id always wins, which a mission whose knowledge was learned under that
    rule keeps."""
    fast_death_notice: bool = False
    """R5: a teammate that the transport reports gone stops counting as working on a task
    at once, instead of after τ of silence."""


class RobotParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """All ALLIANCE parameters of one robot r_i."""

    robot: Name
    theta: Positive
    """θ: activation threshold, shared by the fleet."""
    rho: Positive
    """ρ_i: broadcast rate of the current activity (messages/s)."""
    tau: Positive
    """τ_i: silence after which a teammate's claim is stale (s)."""
    tasks: list[Name]
    """The mission's tasks T."""
    teammates: list[Name]
    """The other robots r_i knows of at the start (more may join at run time)."""
    behavior_sets: list[BehaviorSetParams]
    extensions: Extensions = msgspec.field(default_factory=Extensions)

    def behavior_set(self, name: str) -> BehaviorSetParams:
        for bs in self.behavior_sets:
            if bs.name == name:
                return bs
        raise KeyError(name)


def robot_params(data: Mapping[str, Any] | RobotParams, source: str = "<python>") -> RobotParams:
    """Decode ``data`` into validated :class:`RobotParams`; errors name ``source`` and the field."""
    raw = msgspec.to_builtins(data) if isinstance(data, RobotParams) else data
    try:
        params = msgspec.convert(raw, RobotParams)
    except msgspec.ValidationError as exc:
        raise field_error(source, exc) from None
    _check_semantics(params, source)
    return params


def validate(params: RobotParams, source: str = "<python>") -> RobotParams:
    """Check a Struct built in code as strictly as decoded data; returns it unchanged."""
    robot_params(params, source)
    return params


def _check_semantics(p: RobotParams, source: str) -> None:
    def fail(field: str, expected: str) -> None:
        raise ConfigError(source, field, expected)

    if not math.isfinite(p.theta):
        fail("theta", "a finite threshold (an infinite θ means no behavior set ever activates)")
    for name, value in (("rho", p.rho), ("tau", p.tau)):
        if not math.isfinite(value):
            fail(name, "a finite positive number")
    if len(set(p.tasks)) != len(p.tasks):
        fail("tasks", "each task named once")
    if p.robot in p.teammates:
        fail("teammates", f"other robots only (found the robot itself, {p.robot!r})")
    if len(set(p.teammates)) != len(p.teammates):
        fail("teammates", "each teammate named once")
    if not p.behavior_sets:
        fail("behavior_sets", "at least one behavior set")
    seen: set[str] = set()
    known_tasks = set(p.tasks)
    known_mates = set(p.teammates)
    for idx, bs in enumerate(p.behavior_sets):
        at = f"behavior_sets[{idx}]"
        if bs.name in seen:
            fail(f"{at}.name", f"a name not used by another behavior set (duplicate {bs.name!r})")
        seen.add(bs.name)
        if bs.task not in known_tasks:
            fail(f"{at}.task", f"one of the mission's tasks {sorted(known_tasks)}, not {bs.task!r}")
        for fname in ("delta_fast", "delta_slow", "phi", "psi", "lambda_"):
            if not math.isfinite(getattr(bs, fname)):
                fail(f"{at}.{fname.rstrip('_')}", "a finite positive number")
        if bs.delta_fast <= bs.delta_slow:
            # (a mission file gives these as waits, θ/δ: name them too)
            fail(
                f"{at}.delta_fast",
                f"{bs.name!r}: greater than its delta_slow {bs.delta_slow:.4g} per s (a wait "
                f"of {p.theta / bs.delta_slow:.4g} s), so a wait_fast shorter than its "
                f"wait_slow; got {bs.delta_fast:.4g} per s (a wait of "
                f"{p.theta / bs.delta_fast:.4g} s)",
            )
        for mate, tp in bs.teammates.items():
            where = f"{at}.teammates.{mate}"
            if mate not in known_mates:
                fail(where, f"one of the robot's teammates {sorted(known_mates)}, not {mate!r}")
            if tp.delta_slow is not None and bs.delta_fast <= tp.delta_slow:
                fail(
                    f"{where}.delta_slow",
                    f"less than delta_fast ({bs.delta_fast}); got {tp.delta_slow}",
                )
            overrides: tuple[tuple[str, float | None], ...] = (
                ("phi", tp.phi),
                ("delta_slow", tp.delta_slow),
            )
            for fname, maybe in overrides:
                if maybe is not None and not math.isfinite(maybe):
                    fail(f"{where}.{fname}", "a finite positive number")
        for via, tp in bs.claims_via.items():
            where = f"{at}.claims_via.{via}"
            if tp.delta_slow is not None and not (0.0 < tp.delta_slow < bs.delta_fast):
                fail(
                    f"{where}.delta_slow",
                    f"less than delta_fast ({bs.delta_fast}); got {tp.delta_slow}",
                )
            if tp.phi is not None and not math.isfinite(tp.phi):
                fail(f"{where}.phi", "a finite positive number")
