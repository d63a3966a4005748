"""The documentation stays true to the repository: every relative link and image of
README.md, docs/*.md and missions/*/README.md resolves (anchors included), the scenario
page names every fault and expectation kind the scenario format has, every figure the
pages show is one that scripts/figures.sh draws, and nothing cites the model by a file
the repository does not hold."""

from __future__ import annotations

import re
import subprocess
import unicodedata
from pathlib import Path
from typing import get_args

import pytest

from alliance_net.messages import FaultKind, WorldFaultKind
from chaos.scenario import EXPECT_KINDS, FAULT_KINDS

ROOT = Path(__file__).resolve().parent.parent
PAGES = sorted(
    [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "missions").glob("*/README.md")]
)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.M)


def _prose(page: Path) -> str:
    """The page without its fenced code blocks (code may hold brackets that are no links)."""
    return FENCE.sub("", page.read_text(encoding="utf-8"))


def _slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped but hyphens,
    spaces as hyphens."""
    text = re.sub(r"[`*_]", "", heading).strip().lower()
    kept = "".join(c for c in text if c in " -" or unicodedata.category(c)[0] in ("L", "N"))
    return kept.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    return {_slug(h) for h in HEADING.findall(_prose(page))}


def _links(page: Path) -> list[str]:
    return [t for t in LINK.findall(_prose(page)) if not re.match(r"^[a-z]+:", t)]


def test_the_pages_are_found() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"README.md", "docs/model.md", "docs/scenarios.md"} <= names
    assert "missions/box_pushing/README.md" in names


def test_the_slug_is_githubs() -> None:
    assert _slug("5. L-ALLIANCE: learning the parameters") == "5-l-alliance-learning-the-parameters"
    assert _slug("The paper's numbers beside ours") == "the-papers-numbers-beside-ours"
    assert _slug("`alliance compare`, measured") == "alliance-compare-measured"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(page: Path) -> None:
    broken = []
    for target in _links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            broken.append(
                f"{target}: no file {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest}"
            )
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not broken, f"{page.relative_to(ROOT)}: broken links: {broken}"


def test_a_broken_link_is_caught(tmp_path: Path) -> None:
    page = tmp_path / "p.md"
    (tmp_path / "there.md").write_text("# Here it is\n", encoding="utf-8")
    page.write_text(
        "[ok](there.md#here-it-is) [gone](missing.md) [web](https://example.org)\n"
        "```\n[in code](nowhere.md)\n```\n",
        encoding="utf-8",
    )
    assert _links(page) == ["there.md#here-it-is", "missing.md"]
    assert _anchors(tmp_path / "there.md") == {"here-it-is"}


def test_the_scenario_page_names_every_kind() -> None:
    text = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    kinds = [*FAULT_KINDS, *EXPECT_KINDS, *get_args(FaultKind), *get_args(WorldFaultKind)]
    missing = [k for k in kinds if f"`{k}`" not in text]
    assert not missing, f"docs/scenarios.md does not describe: {missing}"


def _figures_sh_targets() -> set[str]:
    text = (ROOT / "scripts" / "figures.sh").read_text(encoding="utf-8")
    return set(re.findall(r"=([A-Za-z0-9_]+\.png)", text))


def test_every_figure_shown_is_drawn_by_figures_sh() -> None:
    drawn = _figures_sh_targets()
    assert "box_seize_activity.png" in drawn
    shown = {
        (page.parent / t).resolve().name
        for page in PAGES
        for t in _links(page)
        if t.endswith(".png")
    }
    assert shown, "no figure found in the pages"
    assert not shown - drawn, f"figures no command draws: {sorted(shown - drawn)}"


def test_figures_sh_lists_its_sets_and_refuses_an_unknown_one() -> None:
    script = ROOT / "scripts" / "figures.sh"
    listed = subprocess.run(
        ["bash", str(script), "--list"], capture_output=True, text=True, timeout=30, check=False
    )
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.startswith("box_seize: alliance chaos box_seize -> ")
    unknown = subprocess.run(
        ["bash", str(script), "no_such_set"],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert unknown.returncode == 2
    assert "no figure set 'no_such_set'" in unknown.stderr


def test_nothing_cites_a_model_file_the_repository_lacks() -> None:
    files = subprocess.run(
        ["git", "ls-files", "*.py", "*.toml", "*.md"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    if files.returncode != 0:
        pytest.skip("not a git checkout")
    citing = [
        f
        for f in files.stdout.split()
        if f != "tests/test_docs.py" and "ALLIANCE.md" in (ROOT / f).read_text(encoding="utf-8")
    ]
    assert not citing, f"cite ALLIANCE.md (docs/model.md is the model): {citing}"
