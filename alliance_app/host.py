"""The host daemon (``alliance host DEPLOYMENT --name H``): one a machine of a fleet across
machines. It starts and supervises that machine's processes of the fleet, as the
launcher asks over the bus, and carries out the chaos controller's process faults there.

It runs the router first if the deployment puts the router on its host, then joins the
fleet as a client (``host``/``H``) and answers :class:`ProcessControl` requests on
``host/H/ctl`` with a :class:`HostReport` on ``host/H/status``, which it also sends every
second and whenever one of its processes ends. Each child is a fresh interpreter in its
own process group that dies with the daemon (see :mod:`alliance_net.launcher`); the
daemon's own files are ``<out>/host-H.json`` (what it runs, pids and exit statuses) and
``<out>/logs/``. SIGTERM or SIGINT, or an ``exit`` request, stops every child (agents,
then the world, the recorder, the router last) and ends it.

What a host keeps is the host's: the launcher's requests say ``@out``, ``@knowledge``,
``@keys`` and ``@connect`` and the daemon puts in its own run directory, knowledge folder,
credentials and router endpoint.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import time
from collections.abc import Callable
from pathlib import Path

from alliance_net.bus.base import Bus
from alliance_net.deployment import Deployment
from alliance_net.launcher import Child, Processes
from alliance_net.messages import HostProcess, HostReport, ProcessControl
from alliance_net.missions import package_of
from alliance_net.stopflag import StopFlag

log = logging.getLogger("alliance.host")

ANSWERS_KEPT = 1000
"""Answers kept to give again to a request sent twice (the latest so many)."""
REPORT_EVERY = 1.0
"""Wall seconds between two unprompted reports."""
STOP_ORDER = ("agent", "world", "recorder", "router")
"""The order a host stops its processes in: agents first, the recorder after what it
records, the router (every message goes through it) last."""


ROUTER_READY = "router listening on"
"""What ``alliance router`` logs once its session listens."""


def router_argv(deployment: Deployment) -> list[str]:
    argv = ["router", "--listen", deployment.spec.router.listen, "--fleet", deployment.fleet]
    keys = deployment.keys()
    if keys is not None:
        argv += ["--keys", str(keys)]
    return argv


class HostDaemon:
    """The processes of one host of a deployment, and the requests that act on them."""

    def __init__(
        self,
        deployment: Deployment,
        name: str,
        command: list[str],
        out: Path | None = None,
    ) -> None:
        deployment.host(name)  # a host of the deployment
        self.deployment = deployment
        self.name = name
        self.out = out or deployment.out()
        self.out.mkdir(parents=True, exist_ok=True)
        self.connect = deployment.connect(name)
        self.processes = Processes(
            deployment.fleet, self.out, [self.connect], command, meta_name=f"host-{name}.json"
        )
        self.processes.extra = {"host": name, "deployment": str(Path(deployment.source).resolve())}
        self.stop = StopFlag()
        self.bus: Bus | None = None
        self._answered: dict[tuple[str, int], HostReport] = {}
        self._exits: dict[int, int | None] = {}
        self.exiting = False

    # -- the router, before anything can join ---------------------------------------------

    def start_router(self, timeout: float = 30.0) -> Child | None:
        if self.deployment.spec.router.host != self.name:
            return None
        child = self.processes.start(
            "router", "router", self.processes.argv(*router_argv(self.deployment))
        )
        # its log says when it listens (a probe would be a connection it must refuse)
        self.processes.wait_ready(child, ROUTER_READY, timeout)
        listen = self.deployment.spec.router.listen
        if self.deployment.keys() is not None:
            listen = "tls/" + listen.removeprefix("tcp/")
        log.info("router listening on %s (pid %d)", listen, child.pid)
        return child

    # -- serving -------------------------------------------------------------------------

    def serve(self, bus: Bus) -> None:
        """Answer requests until told to exit or stopped by a signal; then stop every
        process of this host."""
        self.bus = bus
        keys = bus.keys
        bus.subscribe(keys.host_ctl(self.name), ProcessControl, self._on_request, faults=False)
        bus.declare_alive()
        self.processes.write_meta({"state": "running"})
        log.info("host %s serving fleet %s (router %s)", self.name, keys.fleet, self.connect)
        last = 0.0
        try:
            while not self.exiting and not self.stop.is_set():
                bus.dispatch(0.2)
                changed = self._note_exits()
                now = time.monotonic()
                if changed or now - last >= REPORT_EVERY:
                    self.report()
                    last = now
        finally:
            self.exiting = True
            self.stop_all()
            self.report()

    def _note_exits(self) -> bool:
        changed = False
        for c in self.processes.children:
            code = c.returncode
            if self._exits.get(c.pid, None) != code:
                self._exits[c.pid] = code
                if code is not None:
                    log.info("%s %s (pid %d) exited with code %s", c.role, c.id, c.pid, code)
                    changed = True
        if changed:
            self.processes.write_meta()
        return changed

    def report(
        self,
        reply_to: tuple[str, int] = ("", 0),
        ok: bool = True,
        error: str = "",
        result: int = 0,
    ) -> HostReport:
        msg = HostReport(
            host=self.name,
            pid=os.getpid(),
            processes=tuple(
                HostProcess(c.role, c.id, c.pid, c.started, c.returncode)
                for c in self.processes.children
            ),
            reply_to=reply_to,
            ok=ok,
            error=error,
            result=result,
            exiting=self.exiting,
        )
        if self.bus is not None and not self.bus.closed:
            self.bus.publish(self.bus.keys.host_status(self.name), msg)
        return msg

    def _on_request(self, _key: str, req: ProcessControl, _sender: str) -> None:
        tag = (req.requester, req.seq)
        if tag in self._answered:  # sent again: answer again, do not do it twice
            if self.bus is not None:
                self.bus.publish(self.bus.keys.host_status(self.name), self._answered[tag])
            return
        try:
            result = self.handle(req)
            reply = self.report(tag, result=result)
        except (ValueError, OSError, RuntimeError) as exc:
            log.warning("request %s %s %s refused: %s", req.request, req.role, req.id, exc)
            reply = self.report(tag, ok=False, error=str(exc))
        self._answered[tag] = reply
        while len(self._answered) > ANSWERS_KEPT:  # the oldest first (dicts keep order)
            del self._answered[next(iter(self._answered))]

    def handle(self, req: ProcessControl) -> int:
        """Carry out one request; its result (a pid, or whether a signal reached one)."""
        if req.request == "status":
            return 0
        if req.request == "exit":
            log.info("asked to exit by %s", req.requester or "?")
            self.exiting = True
            return 0
        if req.request == "start":
            return self._start(req)
        if req.request == "signal":
            sig = _signal_named(req.signal)
            done = self.processes.signal(req.role, req.id, sig)
            log.info("%s to %s %s%s", sig.name, req.role, req.id, "" if done else " (not running)")
            return int(done)
        if req.request == "stop":
            picked = [
                c
                for c in self.processes.children
                if ((req.role == "*" and c.role != "router") or c.role == req.role)
                and (req.id in ("*", c.id))
            ]
            self.processes.stop(picked, req.grace)
            self._note_exits()
            return len(picked)
        raise ValueError(f"unknown request {req.request!r}")

    def _start(self, req: ProcessControl) -> int:
        self._check_placed(req.role, req.id)
        _check_command(req.role, req.id, list(req.args))
        running = self.processes.child(req.role, req.id)
        if running is not None and running.alive():
            raise ValueError(f"{req.role} {req.id} runs already (pid {running.pid})")
        args = self.localize(list(req.args))
        if req.knowledge_from == "shipped" and req.role == "agent":
            self._seed_knowledge(args, req.id)
        logs = (
            self.out / req.run / "logs"
            if req.run and "/" not in req.run and req.run not in (".", "..")
            else None
        )
        child = self.processes.start(req.role, req.id, self.processes.argv(*args), logs)
        log.info("started %s %s (pid %d)", req.role, req.id, child.pid)
        return child.pid

    def _check_placed(self, role: str, member: str) -> None:
        """Only what the deployment puts on this host starts here."""
        where = self.deployment.host_of(role, member)
        if where != self.name:
            raise ValueError(f"{role} {member} runs on {where}, not on {self.name}")

    def localize(self, args: list[str]) -> list[str]:
        """The launcher's words for what each host has its own of, as this host has them."""
        keys = self.deployment.keys()
        local = {
            "@knowledge": str(self.deployment.knowledge()),
            "@connect": self.connect,
            "@keys": str(keys) if keys is not None else "",
        }
        out = []
        for a in args:
            if a == "@out" or a.startswith("@out/"):
                if ".." in Path(a[len("@out/") :]).parts:
                    raise ValueError(f"{a!r}: a run directory inside this host's run directory")
                a = str(self.out) + a[len("@out") :]
            out.append(local.get(a, a))
        return out

    def _seed_knowledge(self, args: list[str], robot: str) -> None:
        """The mission's shipped knowledge of ``robot`` into the agent's knowledge folder
        (its ``--knowledge``), unless it has some there already."""
        if len(args) < 2 or "--knowledge" not in args[:-1]:
            return
        pkg = package_of(args[1])
        source = pkg.knowledge_path() if pkg is not None else None
        if pkg is None or source is None:
            return
        target = Path(args[args.index("--knowledge") + 1])
        name = f"{pkg.name}-{robot}.json"
        src, dst = source / name, target / name
        if src.is_file() and not dst.exists():
            target.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)

    def stop_all(self) -> None:
        order = [[c for c in self.processes.children if c.role == r] for r in STOP_ORDER]
        order.append([c for c in self.processes.children if c.role not in STOP_ORDER])
        for group in order:
            self.processes.stop(group)
        for c in self.processes.children:
            if not c.log.closed:
                c.log.close()
        self.processes.state = "stopped"
        self.processes.write_meta()


COMMANDS = {"agent": "agent", "world": "world", "recorder": "record"}
HOST_OPTIONS = ("--out", "--knowledge", "--keys", "--connect")
"""Options whose values only the daemon gives (its run directory, knowledge, credentials,
router endpoint): a request names them by their @ words."""
"""The one command line a request may start for each role (the router the daemon starts
itself)."""


def _check_command(role: str, member: str, args: list[str]) -> None:
    """A request starts the process of its role and member, nothing else: ``agent``
    requests run ``agent MISSION --robot <member> ...``, and so on."""
    command = COMMANDS.get(role)
    if command is None:
        raise ValueError(f"a request cannot start a {role}")
    if not args or args[0] != command:
        raise ValueError(f"a {role} request must run {command!r}, not {args[:1]}")
    if role == "agent":
        robots = [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--robot"]
        if robots != [member]:
            raise ValueError(f"an agent request for {member} must give --robot {member} once")
    for i, a in enumerate(args):
        if a in HOST_OPTIONS and (i + 1 >= len(args) or not args[i + 1].startswith("@")):
            raise ValueError(f"{a} is this host's to say: a request gives it as an @ word")
        if a.startswith(("--out=", "--knowledge=", "--keys=", "--connect=")):
            raise ValueError(f"{a.split('=')[0]} is this host's to say")


def _signal_named(name: str) -> signal.Signals:
    try:
        return signal.Signals[name]
    except KeyError:
        raise ValueError(f"unknown signal {name!r}") from None


def run_host(
    deployment: Deployment,
    name: str,
    command: list[str],
    open_bus: Callable[[str], Bus],
    out: Path | None = None,
) -> None:
    """The daemon's life: the router if it is this host's, the bus, requests until the end."""
    daemon = HostDaemon(deployment, name, command, out)
    restore = daemon.stop.catch_signals()
    try:
        daemon.start_router()
        bus = open_bus(daemon.connect)
        try:
            daemon.serve(bus)
        finally:
            bus.close()
    finally:
        daemon.exiting = True
        daemon.stop_all()
        restore()


def systemd_unit(deployment: Deployment, name: str, python: Path, out: Path | None = None) -> str:
    """A systemd unit that runs host ``name``'s daemon as a service: started at boot once
    the network is up, restarted on failure (not after ``alliance down``, which ends it
    with status 0), in the deployment file's folder (where its relative paths point), with
    this host's credentials folder (its bundle) and this Python."""
    workdir = deployment.path.resolve().parent
    args = [str(python), "-m", "alliance_app", "host", str(deployment.path.resolve())]
    args += ["--name", name]
    keys = deployment.keys()
    if keys is not None:
        args += ["--keys", str(keys if keys.is_absolute() else workdir / keys)]
    if out is not None:
        args += ["--out", str(out.resolve())]
    quoted = " ".join(_unit_quote(a) for a in args)
    return (
        "[Unit]\n"
        f"Description=ALLIANCE host daemon {name} of fleet {deployment.fleet}\n"
        "Wants=network-online.target\n"
        "After=network-online.target\n"
        "\n"
        "[Service]\n"
        "Type=simple\n"
        f"WorkingDirectory={workdir}\n"
        f"ExecStart={quoted}\n"
        "Restart=on-failure\n"
        "RestartSec=2\n"
        "KillMode=control-group\n"
        "TimeoutStopSec=40\n"
        "Environment=PYTHONUNBUFFERED=1\n"
        "\n"
        "[Install]\n"
        "WantedBy=multi-user.target\n"
    )


def _unit_quote(arg: str) -> str:
    """An ExecStart word: quoted when it holds a space or a quote (systemd's own rules)."""
    if arg and not any(c in arg for c in " \t\"'\\;$%"):
        return arg
    escaped = arg.replace("\\", "\\\\").replace('"', '\\"').replace("%", "%%").replace("$", "$$")
    return f'"{escaped}"'
