"""The processes of a fleet across machines, as the launcher and the chaos controller see
them: each one started, signalled and stopped by the host daemon of the machine the
deployment puts it on (:mod:`alliance_app.host`), over the fleet's bus.

:class:`DeployedProcesses` has the interface of :class:`alliance_net.launcher.Processes`,
so the one :class:`alliance_app.up.FleetRun` runs a fleet on this machine or across
machines alike; :class:`HostClient` is what both use to ask a daemon.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import signal
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from alliance_net.bus.base import Bus
from alliance_net.deployment import Deployment
from alliance_net.launcher import latest
from alliance_net.messages import HostProcess, HostReport, ProcessControl
from alliance_net.waiting import wait_until

ANSWER_WAIT = 30.0
"""Wall seconds to wait for a daemon's answer (a stop waits its grace on top)."""
RESEND_EVERY = 3.0
"""A request not answered in this long is sent again (the daemon does it once)."""


GONE_AFTER = 1.0
"""A request to a daemon that is not on the bus fails after this long (it may join late)."""


class HostError(RuntimeError):
    """A host daemon refused a request, or did not answer it."""


class HostClient:
    """Requests to the host daemons of one fleet, and their reports."""

    def __init__(self, bus: Bus, hosts: Sequence[str]) -> None:
        self.bus = bus
        self.hosts = list(hosts)
        self.requester = f"{bus.member.role}-{bus.member.id}-{os.getpid()}"
        self._seq = itertools.count(1)
        self.reports: dict[str, HostReport] = {}
        """The last report of each host."""
        self._answers: dict[int, HostReport] = {}
        for h in self.hosts:
            bus.subscribe(bus.keys.host_status(h), HostReport, self._on_report, faults=False)

    def _on_report(self, _key: str, msg: HostReport, _sender: str) -> None:
        if msg.host not in self.hosts:
            return
        self.reports[msg.host] = msg
        requester, seq = msg.reply_to
        if requester == self.requester:
            self._answers[seq] = msg

    def up(self, host: str) -> bool:
        """Whether the daemon of ``host`` is on the bus (its liveliness token)."""
        return ("host", host) in self.bus.members()

    def wait_hosts(self, timeout: float, stop: Any = None) -> list[str]:
        """Wait until every daemon is on the bus and has reported; those missing."""

        def ready() -> bool:
            if stop is not None and stop.is_set():
                return True
            return all(self.up(h) and h in self.reports for h in self.hosts)

        wait_until(ready, timeout, self.bus.dispatch)
        return [h for h in self.hosts if not (self.up(h) and h in self.reports)]

    def ask(self, host: str, timeout: float = ANSWER_WAIT, **fields: Any) -> HostReport:
        """Send a request to the daemon of ``host`` and wait for its answer; a refusal or
        no answer is a :class:`HostError`."""
        seq = next(self._seq)
        req = ProcessControl(requester=self.requester, seq=seq, **fields)
        key = self.bus.keys.host_ctl(host)
        deadline = time.monotonic() + timeout + float(fields.get("grace", 0.0))
        sent = first = 0.0
        while seq not in self._answers:
            now = time.monotonic()
            if now >= deadline:
                raise HostError(
                    f"host {host} did not answer {req.request} {req.role} {req.id} "
                    f"within {timeout:.0f} s" + ("" if self.up(host) else " (it is not on the bus)")
                )
            if sent and not self.up(host) and now - first >= GONE_AFTER:
                raise HostError(f"host {host} left the bus before answering {req.request}")
            if now - sent >= RESEND_EVERY:
                self.bus.publish(key, req)
                first = first or now
                sent = now
            self.bus.dispatch(0.05)
        answer = self._answers.pop(seq)
        if not answer.ok:
            raise HostError(f"host {host}: {answer.error}")
        return answer

    def running(self, host: str) -> list[HostProcess]:
        """The processes of ``host`` that run (its router aside), as its daemon last said."""
        report = self.reports.get(host)
        if report is None:
            return []
        return [p for p in report.processes if p.exit is None and p.role != "router"]

    def runs_router(self, host: str) -> bool:
        report = self.reports.get(host)
        return report is not None and any(p.role == "router" for p in report.processes)

    def wait_gone(self, host: str, timeout: float) -> bool:
        """Until the daemon of ``host`` has left the bus; whether it did."""
        return wait_until(lambda: not self.up(host), timeout, self.bus.dispatch)

    def process(self, host: str, role: str, member: str, pid: int) -> HostProcess | None:
        report = self.reports.get(host)
        if report is None:
            return None
        for p in report.processes:
            if p.role == role and p.id == member and p.pid == pid:
                return p
        return None


@dataclass
class RemoteChild:
    """A process one of the daemons started: the :class:`alliance_net.launcher.Child`
    of a fleet across machines."""

    role: str
    id: str
    argv: list[str]
    host: str
    pid: int
    client: HostClient
    started: float = field(default_factory=time.time)

    @property
    def returncode(self) -> int | None:
        p = self.client.process(self.host, self.role, self.id, self.pid)
        if p is not None:
            return p.exit
        return None if self.client.up(self.host) else -1

    def alive(self) -> bool:
        """Running, as its daemon last said (and the daemon is on the bus: its processes
        die with it)."""
        if not self.client.up(self.host):
            return False
        p = self.client.process(self.host, self.role, self.id, self.pid)
        return p is None or p.exit is None


LOCAL_WORDS = ("--out", "--knowledge", "--keys", "--connect")


class DeployedProcesses:
    """The :class:`alliance_net.launcher.Processes` of a fleet whose processes the host
    daemons of a deployment run. ``bind(bus)`` before anything starts."""

    def __init__(
        self,
        deployment: Deployment,
        out: Path,
        host: str,
        run_knowledge: Path | None,
        write: bool = True,
    ) -> None:
        self.deployment = deployment
        self.write = write
        """Whether this writes ``out/fleet.json`` (the launcher does; an attached controller
        leaves the launcher's file alone)."""
        self.name = deployment.fleet
        self.out = out
        self.host = host
        """The host this launcher runs on."""
        self.connect = [deployment.connect(host)]
        self.run_knowledge = run_knowledge
        """The run's own knowledge folder (a chaos run), or None: the hosts' kept one."""
        self.children: list[RemoteChild] = []
        self.state = "starting"
        self.extra: dict[str, Any] = {}
        self.client: HostClient | None = None
        self.knowledge_from = ""

    def bind(self, bus: Bus) -> HostClient:
        self.client = HostClient(bus, self.deployment.hosts)
        return self.client

    def _client(self) -> HostClient:
        if self.client is None:
            raise RuntimeError("DeployedProcesses.bind(bus) first")
        return self.client

    def argv(self, *args: str) -> list[str]:
        return list(args)  # each daemon puts its own command first

    def portable(self, argv: list[str]) -> list[str]:
        """``argv`` with what differs from host to host as the words the daemons replace:
        ``@out/<run>`` (the run's directory under each host's ``out``), ``@knowledge``
        (each host's kept knowledge), ``@keys`` and ``@connect``."""
        run = f"@out/{self.out.name}"
        out = list(argv)
        for i, word in enumerate(out[:-1]):
            value = out[i + 1]
            if word == "--out":
                out[i + 1] = run
            elif word == "--knowledge":
                inside = self.run_knowledge is not None and Path(value) == self.run_knowledge
                out[i + 1] = f"{run}/knowledge" if inside else "@knowledge"
            elif word == "--keys":
                out[i + 1] = "@keys"
            elif word == "--connect":
                out[i + 1] = "@connect"
        return out

    def start(self, role: str, member: str, argv: list[str]) -> RemoteChild:
        host = self.deployment.host_of(role, member)
        args = self.portable(argv)
        answer = self._client().ask(
            host,
            request="start",
            role=role,
            id=member,
            args=tuple(args),
            knowledge_from=self.knowledge_from if role == "agent" else "",
            run=self.out.name,
        )
        child = RemoteChild(role, member, args, host, answer.result, self._client())
        self.children.append(child)
        self.write_meta()
        return child

    def child(self, role: str, member: str) -> RemoteChild | None:
        return latest(self.children, role, member)

    def signal(self, role: str, member: str, sig: int) -> bool:
        c = self.child(role, member)
        if c is None or not c.alive():
            return False
        answer = self._client().ask(
            c.host, request="signal", role=role, id=member, signal=signal.Signals(sig).name
        )
        return bool(answer.result)

    def stop(self, children: Sequence[RemoteChild], grace: float = 5.0) -> None:
        for c in children:
            if c.alive():
                self._client().ask(c.host, request="stop", role=c.role, id=c.id, grace=grace)

    def stop_all(
        self, grace: float = 5.0, last_roles: Sequence[str] = ("world", "recorder", "router")
    ) -> None:
        """Every host's agents first, then the world, then the recorder (the routers stay:
        the daemons stop them when they exit)."""
        client = self._client()
        for role in ("agent", *(r for r in last_roles if r != "router")):
            for h in self.deployment.hosts:
                if client.up(h):  # (a host gone meanwhile took its processes with it)
                    with contextlib.suppress(RuntimeError):
                        client.ask(h, request="stop", role=role, id="*", grace=grace)
        self.state = "stopped"
        self.write_meta()

    def meta(self) -> dict[str, Any]:
        d = self.deployment
        return {
            **self.extra,
            "fleet": self.name,
            "state": self.state,
            "launcher_pid": os.getpid(),
            "launcher_host": self.host,
            "prefix": f"alliance/{self.name}",
            "connect": self.connect,
            "deployment": str(Path(d.source).resolve()),
            "hosts": {h: {"connect": d.connect(h)} for h in d.hosts},
            "processes": [
                {
                    "role": c.role,
                    "id": c.id,
                    "host": c.host,
                    "pid": c.pid,
                    "argv": c.argv,
                    "started": c.started,
                    "exit": c.returncode,
                }
                for c in self.children
            ],
        }

    def write_meta(self, extra: dict[str, Any] | None = None) -> None:
        if extra:
            self.extra.update({k: v for k, v in extra.items() if k != "state"})
            if "state" in extra:
                self.state = str(extra["state"])
        if not self.write:
            return
        path = self.out / "fleet.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(msgspec.json.format(msgspec.json.encode(self.meta()), indent=2))
        os.replace(tmp, path)
