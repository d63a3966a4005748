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


def run_app(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    """``alliance ARGS`` as a user runs it, to its end (its output captured)."""
    return subprocess.run(
        [sys.executable, "-m", "alliance_app", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def chaos(*args: str) -> tuple[int, str]:
    """``alliance chaos ARGS`` as a user runs it: (exit status, what it printed)."""
    out = run_app("chaos", *args)
    return out.returncode, out.stdout + out.stderr


def check_shipped_run(name: str, out: Path, code: int, text: str) -> dict[str, Any]:
    """What every run of a shipped scenario must show: it passed, nobody dropped a message
    as malformed, and its report has the figures and the rerun command. Its verdict."""
    assert code == 0, text
    verdict: dict[str, Any] = json.loads((out / "verdict.json").read_text())
    assert verdict["passed"] is True
    assert all(e["passed"] for e in verdict["expectations"])
    assert f"verdict of {name}: PASSED" in text
    # one decoder a key: nobody dropped a message as malformed in the whole run
    assert verdict["malformed"], "no member's counters reached the record"
    members = set(verdict["malformed"])  # a member killed early may have sent none
    assert {"world/world", "launcher/launcher", "recorder/recorder"} <= members, members
    assert any(m.startswith("agent/") for m in members), members
    assert sum(verdict["malformed"].values()) == 0, verdict["malformed"]
    page = out / "report.html"
    assert f"report: {page}" in text
    body = page.read_text()
    motivation = sorted(p.name for p in out.glob("motivation-*.png"))
    assert motivation, "no motivation figure"
    for png in ("activity.png", motivation[0], "progress.png"):
        assert (out / png).stat().st_size > 10_000  # a drawn figure, not an empty file
        assert f"src='{png}'" in body
    assert "PASSED" in body
    assert f"Rerun: <code>alliance chaos {name} --seed {verdict['seed']}</code>" in body
    assert "<h2>Bus counters</h2>" in body
    assert "evidence" not in body and "{&quot;" not in body  # sentences, not raw JSON
    return verdict
