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
from typing import Any

from alliance_net.waiting import wait_until


def ours(pid: int) -> bool:
    """Whether ``pid`` is a live (not zombie) process of this project: ``python -m
    alliance_app ...`` or the ``alliance`` command."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    words = cmd.split(b"\0")
    return state != "Z" and (
        b"alliance_app" in cmd or any(w.rsplit(b"/", 1)[-1] == b"alliance" for w in words[:2])
    )


def _signal(pid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, sig)


def _stop_launcher(
    pid: int,
    fleet: str,
    grace: float,
    echo: Callable[[str], None],
    poll: Callable[[float], object] | None = None,
) -> None:
    """SIGTERM to a fleet's launcher, if it still runs (it stops what it started); SIGKILL
    after ``grace`` s."""
    if not pid or not ours(pid):
        return
    echo(f"stopping the launcher of fleet {fleet} (pid {pid})")
    _signal(pid, signal.SIGTERM)
    if not wait_until(lambda: not ours(pid), grace, poll, interval=0.1):
        echo(f"the launcher did not stop within {grace:.0f} s: killing it")
        _signal(pid, signal.SIGKILL)


def stop_fleet(
    directory: Path, grace: float, echo: Callable[[str], None] = print, keep_hosts: bool = False
) -> int:
    """Stop the fleet of ``directory``; returns how many of its processes were running."""
    path = directory / "fleet.json"
    if not path.is_file():
        raise ValueError(f"{path}: no fleet.json (not the run directory of alliance up)")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    if meta.get("hosts"):
        return stop_deployed(meta, grace, echo, keep_hosts)
    launcher = int(meta.get("launcher_pid", 0))
    children = [int(p["pid"]) for p in meta.get("processes", []) if "pid" in p]
    alive = [p for p in (launcher, *children) if p and ours(p)]
    if launcher and ours(launcher):
        for pid in children:
            if ours(pid):
                _signal(pid, signal.SIGCONT)  # a frozen child could not stop
    _stop_launcher(launcher, str(meta.get("fleet", "?")), grace, echo)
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


def stop_deployed(
    meta: dict[str, Any], grace: float, echo: Callable[[str], None], keep_hosts: bool
) -> int:
    """Stop a fleet across machines: its launcher if it runs here, then, through every host
    daemon, whatever of the fleet still runs there; then the daemons themselves (the
    router's host last), unless ``keep_hosts``. Returns how many processes were running."""
    from alliance_app.deployed import HostClient, HostError
    from alliance_net.bus.base import Member
    from alliance_net.bus.config import BusConfig, with_keys
    from alliance_net.bus.zenoh_bus import ZenohBus
    from alliance_net.keys import Keys

    fleet = str(meta["fleet"])
    config = BusConfig(mode="client", listen=(), connect=tuple(meta["connect"]), faults=False)
    if meta.get("keys"):
        config = with_keys(config, str(meta["keys"]), "chaos")
    bus = ZenohBus(Keys(fleet), Member("chaos", f"down-{os.getpid()}"), config)
    try:
        bus.watch_members()
        hosts = list(meta["hosts"])
        client = HostClient(bus, hosts)
        missing = client.wait_hosts(10.0)
        if missing:
            echo(f"not on the bus (stopped already, or unreachable): {', '.join(missing)}")
        ran = sum(len(client.running(h)) for h in hosts)
        _stop_launcher(int(meta.get("launcher_pid", 0)), fleet, grace, echo, bus.dispatch)
        for h in hosts:
            if client.up(h):
                client.ask(h, request="status", id="daemon")  # what runs there now
            live = client.running(h)
            if live:
                echo(f"{h}: stopping {', '.join(f'{p.role} {p.id}' for p in live)}")
                client.ask(h, request="stop", role="*", id="*", grace=grace)
        if not keep_hosts:
            router_host = next((h for h in hosts if client.runs_router(h)), None)
            last = [router_host] if router_host else []
            for h in [h for h in hosts if h != router_host] + last:
                if not client.up(h):
                    continue
                try:
                    client.ask(h, request="exit", id="daemon")
                except HostError as exc:
                    if client.up(h):  # (the router's host may go before its answer does)
                        echo(f"{h}: {exc}")
                if h != router_host and not client.wait_gone(h, grace):
                    raise OSError(f"the host daemon of {h} did not exit")
                echo(f"{h}: the host daemon exited")
        return ran
    finally:
        bus.close()
