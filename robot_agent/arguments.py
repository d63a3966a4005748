"""A robot's mission arguments, decoded into the types its behaviors declare.

A behavior set (and a blackboard) may declare its arguments as a msgspec Struct, its
``Args`` class attribute::

    class GoToArgs(msgspec.Struct, kw_only=True):
        goal: tuple[float, float]
        speed: float = 0.3

    @behavior("go-to")
    class GoTo(BehaviorSet):
        Args = GoToArgs
        args: GoToArgs  # (for mypy)

What a set gets is merged from the mission file in this order, a later one winning: the
type's ``defaults.args``, the robot's ``robot_args``, the set's own ``args`` (a set's own
value is the most particular: a shipped mission's ``end`` in ``robot_args`` is where a
robot starts, and in a set's ``args`` the end that set works at). The blackboard's arguments
(``ctx.args``) are the type's ``defaults.args`` under the robot's ``robot_args``. Each
Struct takes the keys that are its fields, so one robot's arguments can feed several
sets; a key that no part of the robot takes (no set's, not the blackboard's, not a task
name's ``{placeholder}``) is refused as misspelled, with its field path (once every set
of the robot declares its ``Args``: an untyped set could take any key). All of it is done
by :func:`check_args` when the mission is loaded, before any process starts.

A behavior with no ``Args`` gets a plain dict, as before typed arguments existed: that
form still works but is deprecated (:class:`ArgsDeprecationWarning`), and no key is
checked for it.
"""

from __future__ import annotations

import string
import warnings
from dataclasses import dataclass
from typing import Any

import msgspec

from alliance_net.errors import ConfigError, field_error
from alliance_net.mission import Mission, ResolvedSet, type_field


class ArgsDeprecationWarning(DeprecationWarning):
    """A behavior set that takes its arguments as a dict (declare an ``Args`` Struct)."""


@dataclass(frozen=True)
class RobotArgs:
    """One robot's arguments, decoded."""

    board: Any
    """``ctx.args``: the blackboard's ``Args`` Struct (a dict when it declares none)."""
    sets: dict[str, Any]
    """Behavior set name → what its constructor gets: its ``Args`` Struct, or a dict."""


def struct_of(cls: type) -> type[msgspec.Struct] | None:
    """The ``Args`` a behavior set, competence or blackboard class declares, if any."""
    args = getattr(cls, "Args", None)
    if args is None:
        return None
    if not (isinstance(args, type) and issubclass(args, msgspec.Struct)):
        raise TypeError(f"{cls.__qualname__}.Args: expected a msgspec.Struct class, not {args!r}")
    return args


def fields_of(args: type[msgspec.Struct]) -> set[str]:
    """The keys a Struct takes (as a mission file spells them)."""
    return {f.encode_name for f in msgspec.structs.fields(args)}


def placeholders(task: str) -> set[str]:
    """The ``{names}`` a task's name takes from the robot's arguments."""
    return {name for _t, name, _f, _c in string.Formatter().parse(task) if name}


def _decode(
    args: type[msgspec.Struct], values: dict[str, Any], where: dict[str, str], source: str
) -> msgspec.Struct:
    """``values`` (the keys ``args`` takes) decoded into ``args``; an error names the field
    by where in the file its value came from (``where``: key → that path's prefix)."""
    try:
        return msgspec.convert(values, args)
    except msgspec.ValidationError as exc:
        err = field_error(source, exc)
        key = err.field.split(".", 1)[0].split("[", 1)[0]
        prefix = where.get(key, where[""])
        expected = err.expected
        if expected.startswith("Invalid enum value"):
            allowed = _literal_values(args, key)
            if allowed:
                expected = f"one of {allowed}, not {values.get(key)!r}"
        field = prefix if err.field == "$" else f"{prefix}.{err.field}"  # ($: the whole Struct)
        raise ConfigError(source, field, expected) from None


def _literal_values(args: type[msgspec.Struct], name: str) -> list[Any]:
    """The values a Literal field of ``args`` allows (empty: not a Literal)."""
    import typing

    for f in msgspec.structs.fields(args):
        if f.encode_name == name:
            hint = typing.get_type_hints(args).get(f.name)
            if typing.get_origin(hint) is typing.Literal:
                return list(typing.get_args(hint))
    return []


_warned: set[type] = set()


def _deprecated(cls: type, name: str) -> None:
    if cls in _warned:
        return
    _warned.add(cls)
    warnings.warn(
        f"behavior {name!r} ({cls.__module__}.{cls.__qualname__}) takes its arguments as a "
        "dict: declare them as a msgspec Struct (Args = ...); see docs/writing-a-mission.md",
        ArgsDeprecationWarning,
        stacklevel=3,
    )


def robot_args(mission: Mission, robot: str, classes: dict[str, type], board: type) -> RobotArgs:
    """The decoded arguments of ``robot`` (``classes``: its sets' behavior classes by set
    name; ``board``: its blackboard class); a value of the wrong type or a key nobody takes
    is a :class:`ConfigError` naming the field."""
    source = mission.source
    tname = mission.bodies[robot]
    t = mission.type_of(robot)
    at_type = type_field(tname)
    own = mission.args(robot)
    defaults = dict(t.defaults.args)
    where_robot = {k: f"robot_args.{robot}" for k in own}
    where_defaults = {k: f"{at_type}.defaults.args" for k in defaults}

    board_struct = struct_of(board)
    board_values = {**defaults, **own}
    taken: set[str] = set()
    if board_struct is None:
        board_args: Any = board_values
    else:
        keys = fields_of(board_struct)
        taken |= keys
        where = {"": f"{at_type}.defaults.args", **where_defaults, **where_robot}
        picked = {k: v for k, v in board_values.items() if k in keys}
        board_args = _decode(board_struct, picked, where, source)

    sets: dict[str, Any] = {}
    untyped = False
    resolved: list[ResolvedSet] = mission.sets_of(robot)
    for i, s in enumerate(resolved):
        cls = classes[s.name]
        at_set = f"{at_type}.behavior_sets[{i}].args"
        struct = struct_of(cls)
        own_set = dict(t.behavior_sets[i].args)
        values = {**defaults, **own, **own_set}
        taken |= placeholders(s.task)
        if struct is None:
            untyped = True
            if own_set or defaults or own:
                _deprecated(cls, s.behavior)
            sets[s.name] = mission.set_args(s, robot)
            continue
        keys = fields_of(struct)
        taken |= keys
        for k in own_set:
            if k not in keys:
                raise ConfigError(
                    source,
                    f"{at_set}.{k}",
                    f"an argument of behavior {s.behavior!r}: one of {sorted(keys)} "
                    "(check the spelling)",
                )
        where = {"": at_set, **where_defaults, **where_robot, **{k: at_set for k in own_set}}
        picked = {k: v for k, v in values.items() if k in keys}
        sets[s.name] = _decode(struct, picked, where, source)
    if not untyped:  # every part of the robot says what it takes: the rest is misspelled
        for k, path in {**where_defaults, **where_robot}.items():
            if k not in taken:
                raise ConfigError(
                    source,
                    f"{path}.{k}",
                    f"an argument some part of robot {robot!r} takes: one of {sorted(taken)} "
                    "(check the spelling; a blackboard that reads it declares it in its Args)",
                )
    return RobotArgs(board_args, sets)
