"""The layers of the code, checked from its imports (every one, lazy ones inside functions
too): the library imports nothing above it, the three process packages never import each
other, no package imports the application, and no mission is imported by name.

    alliance_app                                  the command line, up, benchmarks, reports
    missions/*            (plug-ins, found through entry points)
    world_server   robot_agent   chaos            never each other
    alliance_net                                  the library
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
PROJECT = ("alliance_net", "world_server", "robot_agent", "chaos", "missions", "alliance_app")
ALLOWED = {
    "alliance_net": {"alliance_net"},
    "world_server": {"alliance_net", "world_server"},
    "robot_agent": {"alliance_net", "robot_agent"},
    "chaos": {"alliance_net", "chaos"},
    "missions": {"alliance_net", "robot_agent", "chaos", "missions"},
    "alliance_app": {"alliance_net", "world_server", "robot_agent", "chaos", "alliance_app"},
}


def sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every absolute import of a project package in a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return [(n, m) for n, m in out if m.split(".")[0] in PROJECT]


def arrows(package: str) -> list[str]:
    bad = []
    for path in sources(package):
        for line, module in imports(path):
            top = module.split(".")[0]
            rel = path.relative_to(ROOT)
            if top not in ALLOWED[package]:
                bad.append(f"{rel}:{line} imports {module}")
            elif top == "missions" and not str(rel).startswith(f"missions/{module.split('.')[1]}"):
                bad.append(f"{rel}:{line} imports another mission by name: {module}")
    return bad


@pytest.mark.parametrize("package", PROJECT)
def test_no_import_goes_up_or_sideways(package: str) -> None:
    assert sources(package), f"no sources in {package}"
    assert arrows(package) == []


def test_the_checker_sees_an_arrow_upward(tmp_path: Path) -> None:
    bad = tmp_path / "x.py"
    bad.write_text("def f():\n    from alliance_app.cli import app\n    import chaos.scenario\n")
    assert [m for _n, m in imports(bad)] == ["alliance_app.cli", "chaos.scenario"]


# -- no mission's words outside the mission packages -------------------------------------

MISSION_WORDS = re.compile(
    r"(?<![A-Za-z0-9])("
    r"(?i:box(es)?|push\w*|genghis\w*)|r2|R-2"  # box pushing
    r"|(?i:batons?|docks?|docking|dispens\w*|bays?)"  # baton passing
    r"|(?i:spills?|spilled)"  # hazardous waste
    r"|(?i:patrol\w*)"  # patrol
    r")(?![A-Za-z0-9])"
)
"""The shipped missions' vocabulary: box pushing's box, push (pushed, pushing,
push_force...), the R-2 (``R-2``, and ``r2`` as in r2-left) and Genghis-II; baton
passing's baton, dock, dispenser and bay; hazardous waste's spill; patrol. ``_``
and ``-`` separate words here, so ``push_box`` and ``create_box`` count while ``heappush``,
``inbox`` and ``bayesian`` do not. ALLIANCE's reading R2 (docs/model.md section 4) is another
word."""

LEGACY = re.compile(r"#\s*legacy spelling, still accepted")
"""A line that maps a world file's old spelling onto the new one (so that world files of
earlier versions still load) is the one place the old word may stand."""

GENERIC_SUFFIXES = (".py",)
"""The code (the built-in body catalog names robots, not missions: R-2 and Genghis-II)."""


def test_no_missions_words_are_outside_the_mission_packages() -> None:
    """The world, the agent, the controller and the application know no mission: every
    mission's words live in its own package (objectives and features register by kind)."""
    found = []
    for package in PROJECT:
        if package == "missions":
            continue
        for path in sorted((ROOT / package).rglob("*")):
            if path.suffix not in GENERIC_SUFFIXES or not path.is_file():
                continue
            rel = path.relative_to(ROOT)
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if MISSION_WORDS.search(line) and not LEGACY.search(line):
                    found.append(f"{rel}:{n}: {line.strip()}")
    assert found == []


def test_the_vocabulary_pattern_catches_what_it_should() -> None:
    hits = ["push_box", "r2-left", "R-2", "Genghis-II", "a box", "pushed", "moment_for_box"]
    hits += ["baton-1", "[[dispensers]]", "dock 2", "bay-1", "a spill", "patrol-a"]
    misses = ["heappush", "inbox", "outbox", "r20", "checkbox", "reading R2 (a reset)"]
    misses += ["bayesian", "docker", "spillover_x"]
    assert all(MISSION_WORDS.search(h) for h in hits)
    assert not any(MISSION_WORDS.search(m) for m in misses)


def test_every_module_a_process_is_started_as_exists() -> None:
    """``python -m MODULE`` command lines in the code name modules that exist (a package
    moved without them once broke two benchmarks)."""
    import importlib.util

    named = set()
    for package in PROJECT:
        for path in sources(package):
            named |= set(re.findall(r'"-m",\s*"([A-Za-z_.]+)"', path.read_text(encoding="utf-8")))
    assert "alliance_app" in named

    def exists(module: str) -> bool:
        try:
            return importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:  # its parent package is missing
            return False

    assert sorted(m for m in named if not exists(m)) == []
