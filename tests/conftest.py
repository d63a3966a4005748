"""Fixtures shared by several test modules."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def seize_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One real box_seize run (a fleet of processes, through the command line), recorded
    once for the whole session: the record the export and view tests read."""
    out = tmp_path_factory.mktemp("seize") / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "alliance_app", "chaos", "box_seize", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The long tests (marked slow) first, each group in its collection order. run-tests
    deals the tests to its two workers one at a time (``--maxschedchunk 1``), so the
    workers end on short tests, not one of them on a queue of long ones while the other
    idles."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
