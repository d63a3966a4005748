"""The command line, run as a user runs it: a fresh interpreter per command."""

from __future__ import annotations

import re
import subprocess
import sys


def alliance(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "alliance_app", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_missions_lists_each_mission_with_its_robot_types_and_scenarios() -> None:
    out = alliance("missions")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert text.startswith("box_pushing:")
    assert "robot type R-2: robots r2-left, r2-right" in text
    assert "robot type Genghis-II: robots genghis" in text
    assert "box_seize" in text and "box_partition" in text


def test_an_unknown_world_is_one_line_naming_the_shipped_ones() -> None:
    out = alliance("world", "no_such_world", "--fleet", "t-cli-world")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: world 'no_such_world': $: one of the shipped worlds ['box_pushing']"
    ]


def test_bench_decision_prints_the_figure_last() -> None:
    out = alliance("bench", "decision")
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    m = re.fullmatch(r"decision tick: (\d+\.\d) us", last)
    assert m is not None, last
    assert float(m.group(1)) > 0.0
