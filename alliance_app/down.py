"""Stopping a running fleet from its fleet.json (``alliance down``).

Only the pids the fleet's launcher wrote, and only while each is still a process of this
project (its command line runs ``alliance_app``): a pid the system has given to another
program since is left alone.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
from collections.abc import Callable
from pathlib import Path

from alliance_net.waiting import wait_until


def ours(pid: int) -> bool:
    """Whether ``pid`` is a live (not zombie) process of this project."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z" and b"alliance_app" in cmd


def _signal(pid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, sig)


def stop_fleet(directory: Path, grace: float, echo: Callable[[str], None] = print) -> int:
    """Stop the fleet of ``directory``; returns how many of its processes were running."""
    path = directory / "fleet.json"
    if not path.is_file():
        raise ValueError(f"{path}: no fleet.json (not the run directory of alliance up)")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    launcher = int(meta.get("launcher_pid", 0))
    children = [int(p["pid"]) for p in meta.get("processes", []) if "pid" in p]
    alive = [p for p in (launcher, *children) if p and ours(p)]
    if launcher and ours(launcher):
        echo(f"stopping the launcher of fleet {meta.get('fleet', '?')} (pid {launcher})")
        for pid in children:
            if ours(pid):
                _signal(pid, signal.SIGCONT)  # a frozen child could not stop
        _signal(launcher, signal.SIGTERM)
        if not wait_until(lambda: not ours(launcher), grace, interval=0.1):
            echo(f"the launcher did not stop within {grace:.0f} s: killing it")
            _signal(launcher, signal.SIGKILL)
    left = [pid for pid in children if ours(pid)]
    for pid in left:
        _signal(pid, signal.SIGCONT)
        _signal(pid, signal.SIGTERM)
    if left and not wait_until(lambda: not any(ours(p) for p in left), 10.0, interval=0.1):
        for pid in left:
            if ours(pid):
                _signal(pid, signal.SIGKILL)
        wait_until(lambda: not any(ours(p) for p in left), 10.0, interval=0.1)
    still = [p for p in (launcher, *children) if p and ours(p)]
    if still:
        raise OSError(f"processes {still} of the fleet would not stop")
    return len(alive)
