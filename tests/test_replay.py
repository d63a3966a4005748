"""A lockstep run is a function of its scenario and its seed: five runs, three of them with
a busy loop on every core (started and stopped here), give one decision digest; another
seed gives another."""

from __future__ import annotations

from pathlib import Path

import pytest

from alliance_app.bench.replay import cpu_hog, one_run
from tests.fleet_helpers import (
    assert_no_fleet_process_left,
    chaos,
    check_shipped_run,
    run_app,
)

HOGGED = (1, 2, 4)  # which of the five runs have the hog
LOADED = ("box_seize", "box_partition")
"""Replayed five times, three of them under a busy loop on every core."""
REPLAYED = (*LOADED, "box_readd", "box_jitter", "box_loss_events")
"""The shipped scenarios replayed here: the first run of each is checked as every shipped
scenario's run is (tests/test_chaos.py), with its report; the others draw none."""


def digests(
    scenario: str,
    tmp_path: Path,
    *extra: str,
    runs: int = 5,
    hogged: tuple[int, ...] = HOGGED,
    checked_first: bool = True,
) -> list[str]:
    out = []
    for i in range(runs):
        run_dir = tmp_path / f"{scenario}-{i}"
        try:
            with cpu_hog(i in hogged):
                if i == 0 and checked_first:
                    code, text = chaos(scenario, "--out", str(run_dir), *extra)
                    verdict = check_shipped_run(scenario, run_dir, code, text)
                else:  # the digest is what counts here: no report drawn
                    code, _wall, verdict = one_run(scenario, run_dir, *extra, "--no-report")
                    assert not (run_dir / "report.html").exists()
            assert code == 0, (i, verdict.get("expectations"))
            assert verdict["passed"] is True and verdict["time_base"] == "sim"
            assert (run_dir / "summary.txt").exists()
            out.append(str(verdict["digest"]["sha256"]))
        finally:
            assert_no_fleet_process_left(run_dir)
    return out


@pytest.mark.slow
@pytest.mark.exclusive
@pytest.mark.parametrize("scenario", LOADED)
def test_five_runs_of_one_seed_decide_the_same_even_under_load(
    scenario: str, tmp_path: Path
) -> None:
    got = digests(scenario, tmp_path)
    assert len(set(got)) == 1, got


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [s for s in REPLAYED if s not in LOADED])
def test_restarts_delays_and_lost_events_replay_too(scenario: str, tmp_path: Path) -> None:
    """A body added back and its agent started again; delayed, reordered and duplicated
    messages; events lost at random: three runs, one digest. These run beside the other
    worker's tests, which load the machine; no hog of their own, which would slow every
    test of the other worker too (the hogged replays are the exclusive test above)."""
    got = digests(scenario, tmp_path, runs=3, hogged=())
    assert len(set(got)) == 1, got


@pytest.mark.slow
def test_another_seed_gives_another_run(tmp_path: Path) -> None:
    a = digests("box_loss", tmp_path / "a", "--seed", "11", runs=1, checked_first=False)
    b = digests("box_loss", tmp_path / "b", "--seed", "12", runs=1, checked_first=False)
    assert a != b
    # a run's report, not drawn with the run (--no-report), is drawn from its record later
    run_dir = tmp_path / "a" / "box_loss-0"
    drawn = run_app("report", str(run_dir))
    assert drawn.returncode == 0, drawn.stderr
    assert (run_dir / "report.html").exists() and (run_dir / "activity.png").stat().st_size > 10_000


def test_the_digest_says_where_two_runs_part() -> None:
    from chaos.digest import first_difference

    a = {
        "sha256": "x",
        "decisions": {"r1": [[1.0, "+", "push", ""], [3.0, "-", "push", "done"]]},
        "truth": [[0.0, 0.0, {"box.x": 1.0}, False]],
    }
    b = {
        "sha256": "y",
        "decisions": {"r1": [[1.0, "+", "push", ""], [3.5, "-", "push", "done"]]},
        "truth": [[0.0, 0.0, {"box.x": 1.0}, False]],
    }
    assert first_difference(a, dict(a)) is None
    where = first_difference(a, b)
    assert where is not None and where.startswith("first difference at sim 3.00 s: r1's decision 2")


def test_the_digest_says_where_what_a_robot_heard_parts() -> None:
    """In lockstep the digest holds what each robot heard, as the world's frames carried
    it: two runs whose decisions agree but whose deliveries do not are two runs."""
    from chaos.digest import first_difference

    same = {"decisions": {}, "truth": []}
    a = {"sha256": "x", **same, "heard": {"r1": [[0.2, "r2", "activity", 1]]}}
    b = {"sha256": "y", **same, "heard": {"r1": [[0.3, "r2", "activity", 1]]}}
    where = first_difference(a, b)
    assert where is not None and "what r1 heard, message 1" in where, where
    assert where.startswith("first difference at sim 0.20 s")
