"""The record of a run: every message on a fleet's key space, appended as it arrives.

File format (``record.bin`` in the run directory): a sequence of frames, each a 4-byte
big-endian length followed by that many bytes of msgpack encoding the list
``[wall_time, kind, key, sender, payload]`` where kind is ``"msg"`` (payload: the
message's bytes exactly as received), ``"join"`` or ``"leave"`` (membership; key is the
liveliness key). A frame cut short (the recorder was killed mid-write) ends the
readable record; everything before it reads cleanly.

The recorder stores payloads undecoded, so a record keeps even messages this version
cannot decode; the reader decodes by key when asked.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import msgspec

from alliance_net.codec import Decoder
from alliance_net.keys import Keys
from alliance_net.messages import AgentCrash, BusStats, Message, MissionEvent, MotivationTrace
from alliance_net.schema import carried_on

RECORD_FILE = "record.bin"
_LEN = struct.Struct(">I")
_encoder = msgspec.msgpack.Encoder()


@dataclass(frozen=True)
class Entry:
    t: float
    """Wall-clock time (time.time()) when the recorder received it."""
    kind: str
    key: str
    sender: str
    payload: bytes


class RecordWriter:
    """Appends entries and flushes at least every ``flush_every`` seconds."""

    def __init__(self, directory: str | os.PathLike[str], flush_every: float = 0.5) -> None:
        self.path = Path(directory) / RECORD_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[bytes] = open(self.path, "ab")  # noqa: SIM115 - held open for the run
        self._flush_every = flush_every
        self._last_flush = time.monotonic()
        self.count = 0

    def append(
        self, kind: str, key: str, sender: str, payload: bytes, t: float | None = None
    ) -> None:
        body = _encoder.encode([time.time() if t is None else t, kind, key, sender, payload])
        self._f.write(_LEN.pack(len(body)) + body)
        self.count += 1
        self.maybe_flush()

    def maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self._flush_every:
            self.flush()

    def flush(self) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._f.closed:
            self.flush()
            self._f.close()


def read_entries(directory: str | os.PathLike[str]) -> Iterator[Entry]:
    """Every complete entry of a record, in order; stops quietly at a cut-off tail."""
    with open(Path(directory) / RECORD_FILE, "rb") as f:
        yield from _read_from(f)


_ENTRY = msgspec.msgpack.Decoder(tuple[float, str, str, str, bytes])


def _read_from(f: IO[bytes]) -> Iterator[Entry]:
    """The complete entries from ``f``'s position on. Ends at a cut-off tail or a frame
    that does not decode, with ``f`` at the start of it (read again once it is whole)."""
    while True:
        start = f.tell()
        head = f.read(_LEN.size)
        if len(head) < _LEN.size:
            f.seek(start)
            return
        (n,) = _LEN.unpack(head)
        body = f.read(n)
        if len(body) < n:
            f.seek(start)
            return
        try:
            t, kind, key, sender, payload = _ENTRY.decode(body)
        except msgspec.DecodeError:
            f.seek(start)
            return
        yield Entry(t, kind, key, sender, payload)


class KeyDecoder:
    """Decodes a fleet's payloads by the type the schema says their key carries."""

    def __init__(self, keys: Keys) -> None:
        self.keys = keys
        self._decoders: dict[Any, Decoder[Any]] = {}
        self._types: dict[str, Any | None] = {}
        self.undecodable = 0

    def type_of(self, key: str) -> Any | None:
        """What the schema says ``key`` carries (None: a key outside it or the fleet)."""
        try:
            return self._types[key]
        except KeyError:
            pass
        try:
            type_ = carried_on(self.keys.relative(key))
        except ValueError:
            type_ = None
        self._types[key] = type_
        return type_

    def decode(self, key: str, payload: bytes) -> Message | None:
        type_ = self.type_of(key)
        if type_ is None:
            return None
        d = self._decoders.get(type_)
        if d is None:
            d = self._decoders[type_] = Decoder(type_)
        m: Message | None = d.decode(payload)
        if m is None:
            self.undecodable += 1
        return m


class Record:
    """A run directory's record, decoded by key.

    The file is read and each message decoded once: a Record keeps what it has read, and
    each query reads on from where the last one stopped (a record still being written
    grows between queries; a cut-off tail is read again once it is whole).
    """

    def __init__(self, directory: str | os.PathLike[str], fleet: str | None = None) -> None:
        self.directory = Path(directory)
        self.fleet = fleet or _fleet_of(self.directory)
        self.keys = Keys(self.fleet)
        self._decoder = KeyDecoder(self.keys)
        self._read: list[tuple[Entry, Message | None]] = []
        self._offset = 0

    @property
    def undecodable(self) -> int:
        """How many recorded messages this version cannot decode (each counted once)."""
        self._read_on()
        return self._decoder.undecodable

    def _read_on(self) -> list[tuple[Entry, Message | None]]:
        with open(self.directory / RECORD_FILE, "rb") as f:
            f.seek(self._offset)
            for e in _read_from(f):
                m = self._decoder.decode(e.key, e.payload) if e.kind == "msg" else None
                self._read.append((e, m))
            self._offset = f.tell()
        return self._read

    def entries(self) -> Iterator[Entry]:
        """Every complete entry, in order (as far as the record is written now)."""
        read = self._read_on()
        return (read[i][0] for i in range(len(read)))

    def decoded(self) -> Iterator[tuple[Entry, Message | None]]:
        """Every complete entry with its message (None: membership, a key outside the
        schema, or a payload that does not decode), in order."""
        read = self._read_on()
        return (read[i] for i in range(len(read)))

    def type_of(self, key: str) -> Any | None:
        """What the schema says ``key`` carries (None: a key outside it or the fleet)."""
        return self._decoder.type_of(key)

    def bus_stats(self) -> dict[tuple[str, str], BusStats]:
        """The last counters each member published, by (role, id)."""
        out: dict[tuple[str, str], BusStats] = {}
        for _e, m in self.messages(BusStats):
            if isinstance(m, BusStats):
                out[(m.role, m.id)] = m
        return out

    def messages(self, *types: type[Message]) -> Iterator[tuple[Entry, Message]]:
        """(entry, message) for every decodable message, optionally of the given types.

        A mission event sent more than once (a mission's ``event_copies``) is yielded once:
        its copies are the same message (robot, seq and sim time).
        """
        seen: set[tuple[str, int, float]] = set()
        read = self._read_on()
        for i in range(len(read)):
            e, m = read[i]
            if m is None or (types and not isinstance(m, types)):
                continue
            if isinstance(m, MissionEvent):
                ident = (m.robot, m.seq, m.sim_time)
                if ident in seen:
                    continue
                seen.add(ident)
            yield e, m

    def events(self, kind: str) -> list[MissionEvent]:
        """The mission events of ``kind``, each once (copies dropped), in order of the sim
        time they were sent at."""
        found = (m for _e, m in self.messages(MissionEvent) if isinstance(m, MissionEvent))
        return sorted((m for m in found if m.kind == kind), key=lambda m: m.sim_time)

    def activations(self) -> list[tuple[float, str, str, str]]:
        """(sim time, robot, behavior set, task) of every activation, from the traces."""
        out = []
        for _e, m in self.messages(MotivationTrace):
            assert isinstance(m, MotivationTrace)
            t = m.trace
            if t.activated is not None and t.active_task is not None:
                out.append((t.now, m.robot, t.activated, t.active_task))
        return out

    def spans(self) -> list[ActiveSpan]:
        """Every activation of a behavior set, from its start to its end and why it ended
        (``running``: still active when the record ends), in order of start."""
        open_: dict[str, tuple[str, str, float]] = {}
        out: list[ActiveSpan] = []
        last: dict[str, float] = {}
        for _e, m in self.messages(MotivationTrace):
            assert isinstance(m, MotivationTrace)
            t = m.trace
            before = last.get(m.robot)
            last[m.robot] = t.now
            if t.deactivated is not None and m.robot in open_:
                name, task, t0 = open_.pop(m.robot)
                reason = t.end_reason.value if t.end_reason is not None else "unknown"
                out.append(ActiveSpan(m.robot, name, task, t0, t.now, reason))
            elif m.robot in open_ and t.active != open_[m.robot][0]:
                # another set (or none) active with no end heard: the agent stopped (was
                # killed) and a new one runs; the span ends at the last tick heard of it
                name, task, t0 = open_.pop(m.robot)
                out.append(ActiveSpan(m.robot, name, task, t0, before or t0, "stopped"))
            if t.activated is not None and t.active_task is not None:
                open_[m.robot] = (t.activated, t.active_task, t.now)
        for robot, (name, task, t0) in open_.items():
            out.append(ActiveSpan(robot, name, task, t0, last.get(robot, t0), "running"))
        return _crashed(sorted(out, key=lambda s: (s.start, s.robot)), self._crashes())

    def _crashes(self) -> list[tuple[str, float]]:
        return [
            (m.robot, m.sim_time)
            for _e, m in self.messages(AgentCrash)
            if isinstance(m, AgentCrash)
        ]

    def membership(self) -> Iterator[tuple[float, str, str, str]]:
        """(time, "join"/"leave", role, id)."""
        for e in self.entries():
            if e.kind in ("join", "leave"):
                try:
                    role, member = self.keys.member_of(e.key)
                except ValueError:
                    continue
                yield e.t, e.kind, role, member


def _crashed(spans: list[ActiveSpan], crashes: list[tuple[str, float]]) -> list[ActiveSpan]:
    """A span whose agent crashed while it ran (the last of its robot's to start before
    the crash, ended as ``stopped`` or still ``running``) ended by the crash."""
    out = list(spans)
    for robot, at in crashes:
        before = [i for i, s in enumerate(out) if s.robot == robot and s.start <= at]
        if before and out[before[-1]].reason in ("stopped", "running"):
            i = before[-1]
            s = out[i]
            out[i] = ActiveSpan(s.robot, s.behavior_set, s.task, s.start, s.end, "crashed")
    return out


@dataclass(frozen=True)
class ActiveSpan:
    """One activation of a behavior set by a robot, as its traces in a record show it."""

    robot: str
    behavior_set: str
    task: str
    start: float
    end: float
    reason: str
    """Why it ended: done, failed, feedback, acquiesce_psi, tie_break, ... (running: it was
    active when the record ends; stopped: its agent stopped, killed, and the next one
    activated a set with no end of this one heard; crashed: its agent crashed)."""

    @property
    def length(self) -> float:
        return self.end - self.start


def _fleet_of(directory: Path) -> str:
    meta = directory / "fleet.json"
    if meta.exists():
        data = msgspec.json.decode(meta.read_bytes())
        if isinstance(data, dict) and isinstance(data.get("fleet"), str):
            return str(data["fleet"])
    for e in read_entries(directory):
        parts = e.key.split("/")
        if len(parts) > 2 and parts[0] == "alliance":
            return parts[1]
    raise ValueError(f"{directory}: cannot tell the fleet (no fleet.json, no entries)")
