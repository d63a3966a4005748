"""Missions are plug-ins: packages found by name through the ``alliance.missions`` entry points.

A mission package (the shipped ones live in ``missions/``; a user's own is any installed
distribution) declares one entry point in that group whose object is a
:class:`MissionPackage`: where its mission file, world files and scenarios are, which
modules register its behavior sets and competences, and where its scenario checks live.
In ``pyproject.toml``::

    [project.entry-points."alliance.missions"]
    my_mission = "my_pkg:MISSION"

The runtime knows no mission by name: every "a file, or the name of a shipped one" lookup
(missions, worlds, scenarios) goes through :func:`resolve`.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Literal

from alliance_net.errors import ConfigError

GROUP = "alliance.missions"

Kind = Literal["mission", "world", "scenario"]


@dataclass(frozen=True)
class MissionPackage:
    """What a mission package ships, declared once in its ``__init__``."""

    name: str
    root: Path
    """The folder its files are in (usually ``Path(__file__).parent``)."""
    description: str = ""
    mission_file: str = "mission.toml"
    worlds: Mapping[str, str] = field(default_factory=dict)
    """World name → file (relative to ``root``)."""
    scenarios: str = "scenarios"
    """Folder of its scenario files (relative to ``root``); each ``<name>.toml``."""
    modules: tuple[str, ...] = ()
    """Modules imported before its mission runs: they register its behavior sets and
    competences."""
    world_parts: tuple[str, ...] = ()
    """Modules that register the package's own world parts (objective kinds and features,
    :mod:`alliance_net.worlds.parts`), imported in every process before a world file is
    read; they import nothing above ``alliance_net``."""
    checks: str = ""
    """The module of its scenario checks (``predicate`` expectations name a function in it)."""
    status_keys: tuple[str, ...] = ()
    """Ground-truth keys a running fleet's status line shows."""
    default: bool = False
    """The mission ``alliance up`` runs when none is named."""
    default_scenario: str = ""
    """The scenario ``alliance chaos`` runs when none is named (of the default mission)."""
    knowledge: str = ""
    """A folder (relative to ``root``) of L-ALLIANCE knowledge the mission ships: what its
    robots learned in earlier trials, one ``<mission>-<robot>.json`` each. A fleet starts
    with it unless its knowledge directory already holds that robot's file (or the
    scenario says ``knowledge = "none"``)."""
    labels: Mapping[str, str] = field(default_factory=dict)
    """Behavior set → the label the report's figures give it (a paper's abbreviations)."""
    trial_duration: float = 900.0
    """Sim seconds a trial of ``alliance trials`` may last (it ends at the mission's
    completion)."""

    @property
    def mission_path(self) -> Path:
        return self.root / self.mission_file

    def world_paths(self) -> dict[str, Path]:
        return {name: self.root / f for name, f in self.worlds.items()}

    def knowledge_path(self) -> Path | None:
        return self.root / self.knowledge if self.knowledge else None

    def scenario_paths(self) -> dict[str, Path]:
        folder = self.root / self.scenarios
        if not folder.is_dir():
            return {}
        return {p.stem: p for p in sorted(folder.glob("*.toml"))}

    def import_modules(self) -> None:
        for m in self.modules:
            importlib.import_module(m)


@functools.cache
def installed() -> dict[str, MissionPackage]:
    """Every installed mission package, by name (read once per process)."""
    found: dict[str, MissionPackage] = {}
    origin: dict[str, str] = {}
    for ep in entry_points(group=GROUP):
        try:
            pkg = ep.load()
        except Exception as exc:  # a broken plug-in is named, never a traceback
            raise ConfigError(
                f"entry point {ep.name} = {ep.value!r}", GROUP, f"an importable object ({exc})"
            ) from None
        if not isinstance(pkg, MissionPackage):
            raise ConfigError(
                f"entry point {ep.name} = {ep.value!r}",
                GROUP,
                f"a MissionPackage, not {type(pkg).__name__}",
            )
        if pkg.name in found and origin[pkg.name] != ep.value:
            raise ConfigError(
                f"entry point {ep.value!r}",
                GROUP,
                f"a mission name of its own ({pkg.name!r} is also {origin[pkg.name]!r})",
            )
        found[pkg.name] = pkg
        origin[pkg.name] = ep.value
    return dict(sorted(found.items()))


def default_package() -> MissionPackage:
    """The mission to run when the command line names none: the one that says it is the
    default, else the only one installed."""
    packages = installed()
    marked = [p for p in packages.values() if p.default]
    if marked:
        return marked[0]
    if len(packages) == 1:
        return next(iter(packages.values()))
    raise ConfigError("the command line", "mission", f"a mission's name, one of {list(packages)}")


def package_of(mission_name: str) -> MissionPackage | None:
    """The package of a mission by its name (as a mission file's ``name`` says), if any."""
    return installed().get(mission_name)


def import_all() -> None:
    """Import every installed mission's registering modules (behavior sets, competences), so
    that a mission file may use those of any installed mission."""
    for pkg in installed().values():
        pkg.import_modules()


def import_world_parts() -> None:
    """Register every world part: the generic objective kinds, then each installed
    mission's own (its ``world_parts``), before a world file is decoded."""
    importlib.import_module("alliance_net.worlds.objectives")
    for pkg in installed().values():
        for m in pkg.world_parts:
            importlib.import_module(m)


def shipped(kind: Kind) -> dict[str, Path]:
    """Every file of one kind that the installed missions ship, by name."""
    out: dict[str, Path] = {}
    for pkg in installed().values():
        if kind == "mission":
            out[pkg.name] = pkg.mission_path
        elif kind == "world":
            out.update(pkg.world_paths())
        else:
            out.update(pkg.scenario_paths())
    return out


def resolve(name_or_path: str, kind: Kind) -> Path:
    """A file of ``kind`` from a path, or from the name of one an installed mission ships.

    A value ending in ``.toml``, or naming an existing file, is a path; anything else is a
    name. An unknown name is a :class:`ConfigError` that lists the known ones.
    """
    p = Path(name_or_path)
    if name_or_path.endswith(".toml") or p.is_file():
        return p
    known = shipped(kind)
    if name_or_path not in known:
        raise ConfigError(
            f"{kind} {name_or_path!r}", "$", f"one of the shipped {kind}s {sorted(known)}"
        )
    return known[name_or_path]
