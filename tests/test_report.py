"""The report of a run: one colour per behavior set in every figure, one time axis, the
faults in words, the expectations as sentences, the mission's completion said plainly.

The figures are read back from the record of one real box_seize run (the session's
``seize_run``: a fleet of processes started through the command line); the colours are
those of the figures' artists, each tagged with the behavior set it was drawn for, and
the animation's as it drew them.
"""

from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path

from alliance_app.arena import frame_for
from alliance_app.report import draw_report
from alliance_app.report_style import describe_fault
from alliance_app.scene import Scene, load_scene
from alliance_net.messages import BodyState
from chaos.say import sentence

FIGURES = ("activity.png", "motivation-r2-left.png", "arena.png", "arena.gif")


def test_each_behavior_set_has_one_colour_in_every_figure_of_a_run(
    seize_run: Path, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    shutil.copytree(seize_run, run)
    drawn = draw_report(run)
    expected = load_scene(run).set_colours
    # the mission's every set, the spare Genghis-II's too (the same colours in every run)
    assert set(expected) == {
        "push-left",
        "push-left-far",
        "push-right",
        "push-right-far",
        "push",
        "go-home",
    }
    assert len(set(expected.values())) == len(expected)  # each set its own colour
    seen: dict[str, dict[str, set[str]]] = {}
    for figure in FIGURES:
        colours = drawn.colours[figure]
        # the survivor had all four sets active at some time: each figure draws them
        assert {"push-left", "push-right", "push-right-far"} <= set(colours), figure
        for name, found in colours.items():
            seen.setdefault(name, {})[figure] = found
    for name, by_figure in seen.items():
        for figure, found in by_figure.items():
            assert found == {expected[name]}, (name, figure, found, expected[name])
    # the dead robot's motivation figure draws its sets in the same colours
    dead = drawn.colours["motivation-r2-right.png"]
    assert dead["push-right"] == {expected["push-right"]}


def test_every_time_axis_of_a_run_runs_from_its_start_to_its_end(
    seize_run: Path, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    shutil.copytree(seize_run, run)
    drawn = draw_report(run)
    axes = {name: limits for name, limits in drawn.time_axes.items() if limits}
    # the seized robot decided until 20 s only; its figure still runs to the end
    assert {"activity.png", "motivation-r2-left.png", "motivation-r2-right.png"} <= set(axes)
    assert {lim for limits in axes.values() for lim in limits} == {(0.0, 120.0)}


def test_the_page_says_each_expectation_and_the_mission_in_sentences(seize_run: Path) -> None:
    page = (seize_run / "report.html").read_text()
    verdict = page[page.index("<h2>Verdict") : page.index("<details>")]
    text = html.unescape(re.sub("<[^>]+>", "", verdict))
    assert re.search(r"r2-left took push-right over at 2\d\.\d s, \d\.\d+ s after the fault", text)
    assert "The mission was not complete when the run ended at 120.0 s: box " in text
    assert "does not expect the mission to be complete" in text
    assert "{" not in text and "=" not in text  # no dict dump
    evidence = json.loads((seize_run / "verdict.json").read_text())["expectations"]
    said = sentence(evidence[2], unit=lambda key: "°" if key.endswith("heading_error") else "")
    assert said.startswith("The box heading error stayed within ±") and "45° allowed" in said


def test_a_predicate_is_said_by_its_mission_and_other_evidence_fact_by_fact() -> None:
    partition = {
        "kind": "predicate",
        "passed": True,
        "evidence": {
            "tasks_while_split": {"a": ["push-left", "push-right"]},
            "alternation_after": {"a": 0.0},
        },
    }
    said = sentence(partition, "box_pushing", function="partition_then_one_end")
    assert said.startswith("While partitioned, a activated push-left, push-right.")
    assert "a 0 %" in said
    unknown = {"kind": "predicate", "evidence": {"spare_took_it_at": 70.0, "rows": [{"x": 1}]}}
    assert sentence(unknown) == "spare took it at: 70; rows: 1 (listed below)."
    failed = {"kind": "takeover", "evidence": {"fault_at": 20.0, "task": "t", "taken_over": None}}
    assert sentence(failed) == "Nobody took t over after the fault at 20.0 s."
    late = {"kind": "mission_complete", "evidence": {"completed_at": 90.0, "within": 60.0}}
    assert sentence(late) == "The mission was complete at 90.0 s, later than the 60.0 s allowed."


def test_faults_are_said_in_words() -> None:
    split = {
        "id": "split",
        "kind": "transport",
        "directive": {"kind": "partition", "groups": [["a", "b"], ["c"]], "scope": {"keys": "**"}},
    }
    assert describe_fault(split) == "partition a, b | c"
    heal = {"id": "join", "kind": "heal", "heals": ["split"]}
    assert describe_fault(heal, [split, heal]) == "heal: partition a, b | c ends"
    drop = {"kind": "transport", "directive": {"kind": "drop", "probability": 0.3}}
    assert describe_fault(drop) == "drop 30 % of messages"
    weak = {"kind": "world", "robot": "r1", "world": {"kind": "weaken", "amount": 0.25}}
    assert describe_fault(weak) == "r1 weakened to 25 %"
    assert describe_fault({"kind": "replace", "robot": "r2", "by": "g"}) == "replace r2 by g"
    assert describe_fault({"kind": "thaw", "robot": "r1", "effect": "none: not frozen"}) == (
        "thaw r1 (no effect)"
    )


def test_a_panel_of_a_robot_added_shows_it() -> None:
    """The snapshot at an add precedes the body; the panel shows the first one that has it."""
    body = BodyState(id="r4", kind="R-2", x=1.0, y=1.0, heading=0.0)
    other = BodyState(id="r1", kind="R-2", x=2.0, y=1.0, heading=0.0)
    scene = Scene(
        Path("."),
        None,
        times=[0.8, 1.0, 1.2, 1.4],
        frames=[{"r1": other}, {"r1": other}, {"r1": other, "r4": body}, {"r4": body}],
    )
    assert frame_for(scene, 1.0) == 1  # any other moment: the snapshot at or before it
    assert frame_for(scene, 1.0, "r4") == 2
    assert frame_for(scene, 1.0, "nobody") == 1  # never arrives: as any other moment


def test_a_set_has_its_colour_from_its_mission_whoever_ran_and_none_like_a_robots_name(
    tmp_path: Path,
) -> None:
    """Colours come from the mission's every set: a run in which the spare never decided
    colours the sets as one in which it did, and no set looks like the colour a robot of
    the world (spares included) is named after."""
    from alliance_app.colours import looks_like, named_colour
    from alliance_net.mission import load_mission_file

    (tmp_path / "fleet.json").write_text(json.dumps({"mission": "box_pushing"}))
    two = Scene(tmp_path, None, sets={"r2-left": [("push-left", "push-left")]})
    spare = Scene(tmp_path, None, sets={"genghis": [("push", "push-right")]})
    assert two.set_colours == spare.set_colours
    assert {"push-left", "push", "go-home"} <= set(two.set_colours)

    waste = tmp_path / "waste"
    waste.mkdir()
    (waste / "fleet.json").write_text(json.dumps({"mission": "hazardous_waste"}))
    world = load_mission_file("hazardous_waste").world
    scene = Scene(waste, world, sets={"green": [("report-progress", "report-progress")]})
    names = [named_colour(r) for r in ("green", "blue", "gold")]
    assert len(scene.set_colours) == 5
    for s, c in scene.set_colours.items():
        assert not any(n is not None and looks_like(c, n) for n in names), (s, c)
