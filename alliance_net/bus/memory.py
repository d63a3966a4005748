"""A bus inside one process: for unit tests of the parts above the bus.

Every :class:`MemoryBus` attached to one :class:`MemoryHub` hears the others, with the
same typing, decoding, fault injection and membership semantics as the Zenoh bus. It
is a test double, never a transport of the runtime.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from alliance_net.bus.base import Bus, Member
from alliance_net.clock import WALL, Clock
from alliance_net.keys import Keys, key_matches


class MemoryHub:
    """The shared medium of a set of in-memory buses."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: dict[int, tuple[str, Callable[[str, bytes, bytes], None]]] = {}
        self._tokens: dict[int, tuple[str, MemoryBus]] = {}
        self._watchers: dict[int, tuple[str, Callable[[str, bool], None]]] = {}
        self._next = 0

    def _id(self) -> int:
        self._next += 1
        return self._next

    def put(self, key: str, payload: bytes, sender: bytes) -> None:
        with self._lock:
            targets = [cb for expr, cb in self._subs.values() if key_matches(expr, key)]
        for cb in targets:
            cb(key, payload, sender)

    def subscribe(self, key_expr: str, cb: Callable[[str, bytes, bytes], None]) -> int:
        with self._lock:
            handle = self._id()
            self._subs[handle] = (key_expr, cb)
        return handle

    def unsubscribe(self, handle: int) -> None:
        with self._lock:
            self._subs.pop(handle, None)

    def declare_token(self, key: str, owner: MemoryBus) -> int:
        with self._lock:
            handle = self._id()
            self._tokens[handle] = (key, owner)
            watchers = [cb for expr, cb in self._watchers.values() if key_matches(expr, key)]
        for cb in watchers:
            cb(key, True)
        return handle

    def undeclare_token(self, handle: int) -> None:
        with self._lock:
            entry = self._tokens.pop(handle, None)
            watchers = [(expr, cb) for expr, cb in self._watchers.values()]
        if entry is not None:
            for expr, cb in watchers:
                if key_matches(expr, entry[0]):
                    cb(entry[0], False)

    def watch(self, key_expr: str, cb: Callable[[str, bool], None]) -> int:
        with self._lock:
            handle = self._id()
            self._watchers[handle] = (key_expr, cb)
            present = [k for k, _ in self._tokens.values() if key_matches(key_expr, k)]
        for k in present:
            cb(k, True)
        return handle

    def drop_owner(self, owner: MemoryBus) -> None:
        """Remove everything a bus declared, as a closed or killed session would."""
        with self._lock:
            gone = [h for h, (_, o) in self._tokens.items() if o is owner]
            keys = [self._tokens.pop(h)[0] for h in gone]
            watchers = [(expr, cb) for expr, cb in self._watchers.values()]
            for h in owner._handles:
                self._subs.pop(h, None)
                self._watchers.pop(h, None)
        for k in keys:
            for expr, cb in watchers:
                if key_matches(expr, k):
                    cb(k, False)


class MemoryBus(Bus):
    def __init__(
        self,
        hub: MemoryHub,
        keys: Keys,
        member: Member,
        *,
        faults: bool = True,
        clock: Clock = WALL,
    ) -> None:
        self._hub = hub
        self._handles: list[int] = []
        super().__init__(keys, member, faults=faults, clock=clock)

    def _put(self, key: str, payload: bytes, sender: bytes) -> None:
        self._hub.put(key, payload, sender)

    def _declare_subscriber(self, key_expr: str, sub_id: int) -> object:
        def on_sample(key: str, payload: bytes, sender: bytes) -> None:
            self._deliver_raw(sub_id, key, payload, sender)

        handle = self._hub.subscribe(key_expr, on_sample)
        self._handles.append(handle)
        return handle

    def _undeclare(self, handle: object) -> None:
        assert isinstance(handle, int)
        self._hub.unsubscribe(handle)

    def _declare_token(self, key: str) -> object:
        return self._hub.declare_token(key, self)

    def _undeclare_token(self, token: object) -> None:
        assert isinstance(token, int)
        self._hub.undeclare_token(token)

    def _watch_liveliness(self, key_expr: str) -> object:
        handle = self._hub.watch(key_expr, self._deliver_member)
        self._handles.append(handle)
        return handle

    def _close_transport(self) -> None:
        self._hub.drop_owner(self)

    def kill(self) -> None:
        """Vanish as a crashed process would (same effect on others as close)."""
        self.close()
