"""Running whole fleets from tests: real processes, their own fleet names and ports."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid
from pathlib import Path
from typing import Any

from alliance_app.down import ours
from alliance_net.waiting import wait_until


def fleet_name(tag: str) -> str:
    return f"t-{tag}-{uuid.uuid4().hex[:8]}"


def start_up(out: Path, *args: str) -> subprocess.Popen[str]:
    argv = [
        sys.executable,
        "-m",
        "alliance_app",
        "up",
        "--out",
        str(out),
        "--knowledge",
        str(out / "knowledge"),
    ]
    return subprocess.Popen(
        [*argv, "--fleet", fleet_name(out.name), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def meta(out: Path) -> dict[str, Any]:
    path = out / "fleet.json"
    if not path.exists():
        return {}
    try:
        data: dict[str, Any] = json.loads(path.read_text())
    except json.JSONDecodeError:
        return {}
    return data


def running(pid: int) -> bool:
    """Whether ``pid`` is a live process of this project (zombies and reused pids of
    others do not count)."""
    return ours(pid)


def assert_no_fleet_process_left(out: Path) -> None:
    pids = [p["pid"] for p in meta(out).get("processes", [])]
    assert pids, "fleet.json lists no processes"
    assert wait_until(lambda: not any(running(p) for p in pids), 30.0), [
        p for p in pids if running(p)
    ]


def finish(proc: subprocess.Popen[str], timeout: float = 600.0) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        out, _ = proc.communicate()
        raise
    return proc.returncode, out
