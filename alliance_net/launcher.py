"""Starting, watching and stopping the processes of one fleet on this machine.

Every child is a fresh interpreter (never a fork of a process that holds a Zenoh
session), in its own process group, with its output in ``DIR/logs``. On Linux each child
also asks the kernel for a signal when the launcher dies (SIGKILL for agents, which may be
frozen; SIGTERM for the others), so even a launcher killed with
SIGKILL leaves no orphan behind. :meth:`Fleet.stop_all` ends only the processes this
fleet started, by their process ids: SIGTERM, a grace period, then SIGKILL.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol, TypeVar

import msgspec

from alliance_net.waiting import wait_until

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:  # in the child, before exec
    """Ask the kernel for ``sig`` when the launcher dies. Agents get SIGKILL: an agent the
    chaos controller froze (SIGSTOP) would hold a SIGTERM pending for ever, an orphan."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, sig)
    except OSError:  # not Linux: the launcher's own cleanup is all there is
        pass


@dataclass
class Child:
    role: str
    id: str
    argv: list[str]
    proc: subprocess.Popen[bytes]
    log: IO[bytes]
    started: float = field(default_factory=time.time)
    log_from: int = 0
    """Where this child's output begins in its log (a log is appended to, run after run)."""

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def alive(self) -> bool:
        return self.proc.poll() is None


C = TypeVar("C", bound="Started")


class Started(Protocol):
    role: str
    id: str


def latest(children: Sequence[C], role: str, member: str) -> C | None:
    """The last process started for ``role``/``member`` (a restart starts another)."""
    for c in reversed(children):
        if c.role == role and c.id == member:
            return c
    return None


class Processes:
    """The processes of one fleet that this launcher started.

    ``command`` is how a child process is started (the program and its first arguments,
    such as ``python -m some_app``); :meth:`argv` appends a child's own arguments.
    """

    def __init__(
        self,
        name: str,
        out: Path,
        connect: Sequence[str],
        command: Sequence[str],
        meta_name: str = "fleet.json",
    ) -> None:
        self.name = name
        self.meta_name = meta_name
        """The file (in ``out``) that says what runs: fleet.json, or a host daemon's own."""
        self.out = out
        self.connect = list(connect)
        self.command = list(command)
        self.children: list[Child] = []
        self.state = "starting"
        """What fleet.json says of the fleet: starting, running, stopping, stopped."""
        self.extra: dict[str, Any] = {}
        """More for fleet.json, kept across writes."""
        (out / "logs").mkdir(parents=True, exist_ok=True)

    def argv(self, *args: str) -> list[str]:
        return [*self.command, *args]

    def start(self, role: str, member: str, argv: list[str], logs: Path | None = None) -> Child:
        """Start a child, its output appended to ``logs`` (default ``out/logs``)."""
        folder = logs or self.out / "logs"
        folder.mkdir(parents=True, exist_ok=True)
        log = open(folder / f"{role}-{member}.log", "ab")  # noqa: SIM115
        log_from = log.seek(0, os.SEEK_END)
        # the same hash order in every process and every run (sets of strings iterate in
        # hash order): one seed replays a run
        env = {**os.environ, "PYTHONHASHSEED": "0"}
        death = signal.SIGKILL if role == "agent" else signal.SIGTERM
        proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=env,
            preexec_fn=(lambda: die_with_parent(death))
            if sys.platform.startswith("linux")
            else None,
        )
        child = Child(role, member, argv, proc, log, log_from=log_from)
        self.children.append(child)
        self.write_meta()
        return child

    def child(self, role: str, member: str) -> Child | None:
        return latest(self.children, role, member)

    def wait_ready(self, child: Child, marker: str, timeout: float) -> None:
        """Wait until ``marker`` appears in what ``child`` wrote to its log (a router says
        it listens so, and nothing has to connect to it to find out). A child that ends
        first, or says nothing in time, raises RuntimeError with its log's error line."""
        path = Path(child.log.name)

        def said() -> str:
            try:
                with open(path, "rb") as f:
                    f.seek(child.log_from)
                    return f.read().decode("utf-8", "replace")
            except OSError:
                return ""

        wait_until(lambda: marker in said() or not child.alive(), timeout, interval=0.05)
        text = said()
        if marker not in text:
            lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
            errors = [ln for ln in lines if "error" in ln.lower()]
            why = errors[-1] if errors else (lines[-1] if lines else "its log is empty")
            state = (
                f"ended with status {child.returncode}"
                if not child.alive()
                else f"did not start within {timeout:.0f} s"
            )
            raise RuntimeError(f"the {child.role} {state}: {why} (log: {path})")

    def signal(self, role: str, member: str, sig: int) -> bool:
        c = self.child(role, member)
        if c is None or not c.alive():
            return False
        os.kill(c.pid, sig)
        if sig == signal.SIGKILL:
            c.proc.wait(timeout=30)
        return True

    def stop(self, children: Sequence[Child], grace: float = 5.0) -> None:
        live = [c for c in children if c.alive()]
        for c in live:
            try:
                os.kill(c.pid, signal.SIGCONT)  # a frozen child cannot handle SIGTERM
                os.kill(c.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace
        for c in live:
            try:
                c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait(timeout=30)

    def stop_all(
        self, grace: float = 5.0, last_roles: Sequence[str] = ("world", "recorder", "router")
    ) -> None:
        """Stop agents first, then the world, then the recorder (it records the rest), the
        router (if the fleet has one) last: every message goes through it."""
        order: list[list[Child]] = [
            [c for c in self.children if c.role not in last_roles],
            *([c for c in self.children if c.role == r] for r in last_roles),
        ]
        for group in order:
            self.stop(group, grace)
        for c in self.children:
            if not c.log.closed:
                c.log.close()
        self.state = "stopped"
        self.write_meta()

    def meta(self) -> dict[str, Any]:
        return {
            **self.extra,
            "fleet": self.name,
            "state": self.state,
            "launcher_pid": os.getpid(),
            "prefix": f"alliance/{self.name}",
            "connect": self.connect,
            "processes": [
                {
                    "role": c.role,
                    "id": c.id,
                    "pid": c.pid,
                    "argv": c.argv,
                    "started": c.started,
                    "exit": c.proc.poll(),
                }
                for c in self.children
            ],
        }

    def write_meta(self, extra: dict[str, Any] | None = None) -> None:
        """Write fleet.json (atomically); ``extra`` is kept for every later write."""
        if extra:
            self.extra.update({k: v for k, v in extra.items() if k != "state"})
            if "state" in extra:
                self.state = str(extra["state"])
        data = self.meta()
        path = self.out / self.meta_name
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(msgspec.json.format(msgspec.json.encode(data), indent=2))
        os.replace(tmp, path)


def read_meta(directory: Path) -> dict[str, Any]:
    """A fleet's fleet.json, with its state as it truly is: a fleet whose launcher is no
    longer running is ``dead``, whatever the file last said."""
    path = Path(directory) / "fleet.json"
    data: dict[str, Any] = msgspec.json.decode(path.read_bytes())
    if data.get("state") not in ("stopped", None) and not _running(data.get("launcher_pid")):
        data["state"] = "dead"
    return data


def _running(pid: object) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        try:
            os.kill(pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        return True
