"""A bus member that a test drives: in this process (memory) or as its own OS process (Zenoh).

Both kinds offer the same methods, so one conformance suite runs against both. The
process kind is ``python -m alliance_net.testing.peer``: it opens a :class:`ZenohBus`,
reads JSON commands on stdin, answers one JSON line per command on stdout, and keeps
dispatching its bus between commands.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import msgspec

from alliance_net.bus.base import Bus, Member
from alliance_net.bus.config import BusConfig
from alliance_net.bus.memory import MemoryBus, MemoryHub
from alliance_net.keys import Keys
from alliance_net.messages import ALL_TYPES, Message

TYPES: dict[str, type[Message]] = {t.__name__: t for t in ALL_TYPES}


class _Engine:
    """The command interpreter shared by both kinds of peer (owns one bus)."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.inbox: list[dict[str, Any]] = []
        self.events: list[list[Any]] = []

    def run(self, cmd: dict[str, Any]) -> Any:
        op = cmd["op"]
        bus = self.bus
        if op == "subscribe" and cmd["type"] == "raw":

            def raw_handler(key: str, payload: bytes, sender: str) -> None:
                self.inbox.append(
                    {"key": key, "sender": sender, "msg": payload.hex(), "at": time.monotonic()}
                )

            bus.subscribe_raw(cmd["expr"], raw_handler)
            return True
        if op == "subscribe":
            type_ = TYPES[cmd["type"]]

            def handler(key: str, msg: Message, sender: str) -> None:
                self.inbox.append(
                    {
                        "key": key,
                        "sender": sender,
                        "msg": msgspec.to_builtins(msg),
                        "at": time.monotonic(),
                    }
                )

            bus.subscribe(cmd["expr"], type_, handler)
            return True
        if op == "publish":
            message = msgspec.convert(cmd["msg"], TYPES[cmd["type"]])
            for _ in range(cmd.get("count", 1)):
                bus.publish(cmd["key"], message)
                if cmd.get("interval"):
                    time.sleep(cmd["interval"])
            return True
        if op == "publish_seq":
            # Activity messages numbered 0..count-1, for loss and ordering statistics
            base = cmd["msg"]
            type_ = TYPES[cmd["type"]]
            for i in range(cmd["count"]):
                bus.publish(cmd["key"], msgspec.convert({**base, "seq": i}, type_))
                if cmd.get("interval"):
                    time.sleep(cmd["interval"])
                if i % 64 == 0:
                    bus.dispatch(0.0)
            return True
        if op == "publish_raw":
            payload = bytes.fromhex(cmd["hex"])
            for _ in range(cmd.get("count", 1)):
                bus.publish_raw(cmd["key"], payload)
            return True
        if op == "alive":
            bus.declare_alive()
            return True
        if op == "watch":
            bus.watch_members(
                lambda r, i: self.events.append(["join", r, i, time.monotonic()]),
                lambda r, i: self.events.append(["leave", r, i, time.monotonic()]),
            )
            return True
        if op == "received":
            out = list(self.inbox)
            if cmd.get("clear"):
                self.inbox.clear()
            return out
        if op == "events":
            return list(self.events)
        if op == "members":
            return sorted(list(m) for m in bus.members())
        if op == "counters":
            faults = dict(bus.injector.counters) if bus.injector else {}
            return {
                "bus": dict(bus.counters),
                "faults": faults,
                "active": sorted(bus.injector.active) if bus.injector else [],
                "decode_errors": dict(bus.decode_errors()),
            }
        if op == "now":
            return time.monotonic()
        if op == "close":
            bus.close()
            return True
        raise ValueError(f"unknown op {op!r}")


class LocalPeer:
    """A peer on an in-memory bus, in this process."""

    kind = "memory"

    def __init__(self, hub: MemoryHub, keys: Keys, member: Member) -> None:
        self.member = member
        self._engine = _Engine(MemoryBus(hub, keys, member))

    def call(self, **cmd: Any) -> Any:
        result = self._engine.run(cmd)
        self._engine.bus.dispatch(0.0)
        return result

    def pump(self) -> None:
        if not self._engine.bus.closed:
            self._engine.bus.dispatch(0.0)

    def kill(self) -> None:
        bus = self._engine.bus
        assert isinstance(bus, MemoryBus)
        bus.kill()

    def close(self) -> None:
        self._engine.bus.close()


class ProcessPeer:
    """A peer in its own OS process, over a real Zenoh session."""

    kind = "zenoh"

    def __init__(self, keys: Keys, member: Member, config: BusConfig) -> None:
        self.member = member
        args = [
            sys.executable,
            "-m",
            "alliance_net.testing.peer",
            "--fleet",
            keys.fleet,
            "--role",
            member.role,
            "--id",
            member.id,
            "--config",
            msgspec.json.encode(config).decode(),
        ]
        self.proc = subprocess.Popen(
            args,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self._lines: queue.SimpleQueue[str] = queue.SimpleQueue()
        stdout = self.proc.stdout
        assert stdout is not None

        def pump_lines() -> None:
            for line in stdout:
                self._lines.put(line)
            self._lines.put("")

        threading.Thread(target=pump_lines, daemon=True).start()
        ready = self._read(timeout=60.0)
        if ready != "ready":
            raise RuntimeError(f"peer {member.id} did not start: {ready!r}")

    def _read(self, timeout: float) -> Any:
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError(f"peer {self.member.id} gave no answer in {timeout} s") from None
        if not line:
            raise RuntimeError(f"peer {self.member.id} exited (code {self.proc.poll()})")
        answer = json.loads(line)
        if "error" in answer:
            raise RuntimeError(f"peer {self.member.id}: {answer['error']}")
        return answer["ok"]

    def call(self, timeout: float = 60.0, **cmd: Any) -> Any:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        return self._read(timeout)

    def pump(self) -> None:
        """The process dispatches by itself."""

    def signal(self, sig: int) -> None:
        os.kill(self.proc.pid, sig)

    def kill(self) -> None:
        self.signal(signal.SIGKILL)
        self.proc.wait(timeout=30)

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.signal(signal.SIGCONT)
                self.call(op="close", timeout=10.0)
                assert self.proc.stdin is not None
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except (OSError, RuntimeError, TimeoutError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=30)
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None and not stream.closed:
                stream.close()


def main(argv: list[str] | None = None) -> int:
    from alliance_net.bus.zenoh_bus import ZenohBus

    parser = argparse.ArgumentParser(description="a test-driven bus member")
    parser.add_argument("--fleet", required=True)
    parser.add_argument("--role", default="peer")
    parser.add_argument("--id", required=True)
    parser.add_argument("--config", default="{}")
    ns = parser.parse_args(argv)
    config = msgspec.json.decode(ns.config.encode(), type=BusConfig)
    bus = ZenohBus(Keys(ns.fleet), Member(ns.role, ns.id), config)
    engine = _Engine(bus)
    commands: queue.SimpleQueue[str] = queue.SimpleQueue()

    def read_stdin() -> None:
        for line in sys.stdin:
            commands.put(line)
        commands.put("")

    threading.Thread(target=read_stdin, daemon=True).start()
    print(json.dumps({"ok": "ready"}), flush=True)
    while True:
        if not bus.closed:
            bus.dispatch(0.005)
        try:
            line = commands.get_nowait() if not bus.closed else commands.get()
        except queue.Empty:
            continue
        if not line:
            break
        try:
            result = engine.run(json.loads(line))
            print(json.dumps({"ok": result}), flush=True)
        except Exception as exc:  # report to the driving test, keep serving
            print(json.dumps({"error": f"{type(exc).__name__}: {exc}"}), flush=True)
    bus.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
