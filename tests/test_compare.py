"""ALLIANCE against the alternatives, for real: one fleet of processes per allocator on the
same scenario and seed (alliance compare), each measured from its record and verdict."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from alliance_app.compare import parse_seeds, takeover
from alliance_net.messages import Allocation
from alliance_net.record import Record
from tests.fleet_helpers import assert_no_fleet_process_left


def test_seeds_are_read_as_ranges_and_lists() -> None:
    assert parse_seeds("1-3") == [1, 2, 3] and parse_seeds("4, 7") == [4, 7]
    with pytest.raises(ValueError, match="expected 1-5"):
        parse_seeds("one")


@pytest.mark.slow
def test_each_allocator_runs_a_fleet_and_the_comparison_is_written(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "alliance_app",
            "compare",
            "box_seize",
            "--seeds",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.strip().splitlines()
    assert lines[-1] == "compare: 3 runs; alliance 1 passed, auction 1 passed, central 1 passed"
    rows = list(csv.DictReader((out / "compare.csv").read_text().splitlines()))
    assert [r["allocator"] for r in rows] == ["alliance", "auction", "central"]
    assert (out / "compare.png").stat().st_size > 10_000 and (out / "runs.csv").exists()
    for allocator in ("alliance", "auction", "central"):
        run_dir = out / "box_seize" / allocator / "seed-1"
        try:
            verdict = json.loads((run_dir / "verdict.json").read_text())
            assert verdict["allocator"] == allocator and verdict["passed"]
            record = Record(run_dir)
            sent = [m for _e, m in record.messages(Allocation)]
            # a baseline's own messages, typed in the schema; none under ALLIANCE
            assert bool(sent) == (allocator != "alliance"), allocator
            if allocator == "central":
                assert any(isinstance(m, Allocation) and m.kind == "order" for m in sent)
                meta = json.loads((run_dir / "fleet.json").read_text())
                assert "dispatcher" in {p["role"] for p in meta["processes"]}
            # the seized robot's end is taken over under every allocator
            assert takeover(record, verdict["injections"]) is not None, allocator
        finally:
            assert_no_fleet_process_left(run_dir)
