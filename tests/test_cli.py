"""The command line, run as a user runs it: a fresh interpreter per command."""

from __future__ import annotations

import re
import subprocess
import sys


def alliance(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "alliance_net", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_demo_reports_the_takeover_and_passes() -> None:
    out = alliance("demo")
    assert out.returncode == 0, out.stderr
    assert "as predicted" in out.stdout
    assert out.stdout.rstrip().endswith("result: PASS")


def test_demo_rejects_an_impossible_timeline() -> None:
    out = alliance("demo", "--kill-at", "50", "--revive-at", "20")
    assert out.returncode == 2
    assert "--kill-at" in out.stderr


def test_bench_decision_prints_the_figure_last() -> None:
    out = alliance("bench", "decision")
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    m = re.fullmatch(r"decision tick: (\d+\.\d) us", last)
    assert m is not None, last
    assert float(m.group(1)) > 0.0
