"""What every bus does, whatever carries its bytes.

A bus belongs to one member of one fleet (a role and an id, such as ``agent``/``r1``). It
publishes typed messages under the fleet prefix, stamping each with the sender's id, and
delivers received ones to handlers **in the owner's thread**: the transport's callbacks
only put raw samples on a queue, and :meth:`Bus.dispatch` decodes them, passes them
through the fault injector and calls the handlers. Membership (liveliness) changes are
delivered the same way.

Subclasses provide the transport: :class:`~alliance_net.bus.memory.MemoryBus` (in one
process, for unit tests) and :class:`~alliance_net.bus.zenoh_bus.ZenohBus`.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import queue
import threading
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from alliance_net.clock import WALL, Clock
from alliance_net.codec import Decoder, encode
from alliance_net.faults import FaultInjector, Origin
from alliance_net.keys import Keys, check_chunk, key_owner
from alliance_net.messages import BusStats, FaultDirective, HealDirective, Message
from alliance_net.schema import LOCKSTEP_KEYS, TransportDirective, carried_on, type_name

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)
STATS_EVERY = 1.0
"""Wall seconds between two :class:`BusStats` of one member (and one when it closes)."""
Handler = Callable[[str, M, str], None]
"""handler(key, message, sender id)"""
MemberHandler = Callable[[str, str], None]
"""on_join / on_leave(role, id)"""


class BusClosed(RuntimeError):
    """The bus was closed by its owner; nothing more can be sent or received."""


@dataclass(frozen=True)
class Member:
    role: str
    id: str

    def __post_init__(self) -> None:
        check_chunk(self.role, "role")
        check_chunk(self.id, "member id")


RawHandler = Callable[[str, bytes, str], None]
"""raw handler(key, payload, sender id)"""


@dataclass
class _Subscription:
    id: int
    key_expr: str
    decoder: Decoder[Any] | None
    """None: a raw subscription, handed the payload undecoded."""
    handler: Callable[..., None]
    handle: object = None
    """The transport's own subscriber object."""
    faults: bool = True
    """False: transport faults never touch what this subscription receives (a referee's
    view, such as the world's of the reports its objectives wait for)."""


class Subscription:
    """A handle to stop one subscription."""

    def __init__(self, bus: Bus, sub_id: int) -> None:
        self._bus = bus
        self._id = sub_id

    def close(self) -> None:
        self._bus._unsubscribe(self._id)


# items of the inbox: ("msg", sub_id, key, payload, sender) or ("member", joined, key)
_Item = tuple[Any, ...]


class Bus(ABC):
    """Typed publish/subscribe and membership for one member of one fleet."""

    def __init__(
        self, keys: Keys, member: Member, *, faults: bool = True, clock: Clock = WALL
    ) -> None:
        self.clock = clock
        """Wall time for the fault layer (delays, expiries) and the stats' period."""
        self.keys = keys
        self.member = member
        self.counters: Counter[str] = Counter()
        self.token_puts: Counter[tuple[str, str]] = Counter()
        """(role, id) → how many times a member's token has arrived, including a token that
        came again for a member already seen (a member started again may come that way: no
        leave seen in between)."""
        self.injector = FaultInjector(member.id) if faults else None
        # queue.Queue, not SimpleQueue: a signal arriving during SimpleQueue.get(timeout)
        # could leave the main thread waiting forever in C, its handler never run.
        self._inbox: queue.Queue[_Item] = queue.Queue()
        self._delayed: list[tuple[float, int, _Item]] = []
        self._delayed_sim: list[tuple[float, str, str, int, int, _Item]] = []
        """Copies due at a sim time: (due, sender, key, number, order, item); copies of one
        message (duplicates) keep their order of arrival, which is the same in every run."""
        self.sim_now = 0.0
        """The owner's sim time (an agent sets it from each frame); stamped on what it sends."""
        self.lockstep = False
        """The world runs in lockstep (the owner says so): fault delays count sim time, and
        the lockstep protocol's keys are exempt from faults."""
        self._out_per_key: dict[str, int] = {}  # messages sent, numbered per key
        self.origin: Origin | None = None
        """The stamp of the message being delivered (read it in a handler)."""
        self._faults_seen: tuple[str, ...] = ()
        self._seq = itertools.count()
        self._subs: dict[int, _Subscription] = {}
        self._sub_ids = itertools.count(1)
        self._members: set[tuple[str, str]] = set()
        self._on_join: list[MemberHandler] = []
        self._on_leave: list[MemberHandler] = []
        self._watching = False
        self._closed = False
        self.authenticated = False
        """Under a secured fleet's access control: the sender of a message on a key only
        one member may publish on is that member, not what its attachment says."""
        self._owners: dict[str, str | None] = {}
        """Each key's one publisher (None: several may), worked out once per key."""
        self._lock = threading.Lock()
        self._sender = member.id.encode()
        self._last_stats = self.clock.now()
        if self.injector is not None:
            self.subscribe(keys.chaos, TransportDirective, self._on_directive)

    # -- transport hooks ------------------------------------------------------------

    @abstractmethod
    def _put(self, key: str, payload: bytes, sender: bytes) -> None: ...

    @abstractmethod
    def _declare_subscriber(self, key_expr: str, sub_id: int) -> object: ...

    @abstractmethod
    def _undeclare(self, handle: object) -> None: ...

    @abstractmethod
    def _declare_token(self, key: str) -> object: ...

    @abstractmethod
    def _undeclare_token(self, token: object) -> None: ...

    @abstractmethod
    def _watch_liveliness(self, key_expr: str) -> object: ...

    @abstractmethod
    def _close_transport(self) -> None: ...

    # the transport's callbacks call only these two: they never touch the transport
    def _deliver_raw(self, sub_id: int, key: str, payload: bytes, sender: bytes | None) -> None:
        self._inbox.put(("msg", sub_id, key, payload, sender or b""))

    def _deliver_member(self, key: str, joined: bool) -> None:
        self._inbox.put(("member", joined, key))

    # -- publishing -----------------------------------------------------------------

    def publish(self, key: str, message: Message) -> None:
        self.publish_raw(key, encode(message))

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Send bytes as they are (tests use it to send garbage), stamped with this member's
        id, the message's number and the owner's sim time (see :func:`stamp`)."""
        if self._closed:
            raise BusClosed(f"bus of {self.member.id} is closed")
        # numbered per key: a key's numbers are the same in every run, whatever else (stats,
        # reports) this member sent in between
        n = self._out_per_key[key] = self._out_per_key.get(key, 0) + 1
        self._put(key, payload, stamp(self._sender, n, self.sim_now))
        self.counters["sent"] += 1

    # -- subscribing ----------------------------------------------------------------

    def subscribe(
        self, key_expr: str, type_: type[M] | Any, handler: Handler[M], *, faults: bool = True
    ) -> Subscription:
        """Call ``handler(key, message, sender)`` from :meth:`dispatch` for every message
        received on ``key_expr``. ``type_`` must be what the schema
        (:mod:`alliance_net.schema`) says the key carries: one decoder a subscription.
        Payloads that do not decode are counted (``counters['dropped_malformed']`` and the
        decoder's own counts) and dropped. ``faults=False``: the transport faults in force
        do not apply to this subscription."""
        if self._closed:
            raise BusClosed(f"bus of {self.member.id} is closed")
        try:
            rel = self.keys.relative(key_expr)
        except ValueError:
            rel = key_expr
        carried = carried_on(rel)
        if carried is None:
            raise ValueError(f"key {key_expr!r} is not in the schema (alliance_net.schema)")
        if carried != type_:
            raise ValueError(
                f"key {key_expr!r} carries {type_name(carried)}, not {type_name(type_)}"
            )
        sub_id = next(self._sub_ids)
        sub = _Subscription(sub_id, key_expr, Decoder(type_), handler, faults=faults)
        self._subs[sub_id] = sub
        sub.handle = self._declare_subscriber(key_expr, sub_id)
        return Subscription(self, sub_id)

    def subscribe_raw(self, key_expr: str, handler: RawHandler) -> Subscription:
        """Call ``handler(key, payload, sender)`` with undecoded payloads (for the recorder)."""
        if self._closed:
            raise BusClosed(f"bus of {self.member.id} is closed")
        sub_id = next(self._sub_ids)
        sub = _Subscription(sub_id, key_expr, None, handler)
        self._subs[sub_id] = sub
        sub.handle = self._declare_subscriber(key_expr, sub_id)
        return Subscription(self, sub_id)

    def _unsubscribe(self, sub_id: int) -> None:
        sub = self._subs.pop(sub_id, None)
        if sub is not None and not self._closed:
            self._undeclare(sub.handle)

    def decode_errors(self) -> Counter[str]:
        """Malformed payloads dropped, per subscribed key expression."""
        out: Counter[str] = Counter()
        for s in self._subs.values():
            if s.decoder is not None:
                out[s.key_expr] += s.decoder.dropped_total
        return out

    # -- membership -----------------------------------------------------------------

    def declare_alive(self) -> None:
        """Declare this member's liveliness token: others see it join now and leave when
        this process closes, dies, or stops answering for a lease."""
        self._token = self._declare_token(self.keys.alive(self.member.role, self.member.id))

    def watch_members(
        self, on_join: MemberHandler | None = None, on_leave: MemberHandler | None = None
    ) -> None:
        """Follow who is alive; callbacks run from :meth:`dispatch`. Members already
        alive are reported as joins."""
        if on_join is not None:
            self._on_join.append(on_join)
        if on_leave is not None:
            self._on_leave.append(on_leave)
        if not self._watching:
            self._watching = True
            self._liveliness = self._watch_liveliness(self.keys.all_alive)

    def members(self) -> set[tuple[str, str]]:
        """(role, id) of every member seen alive, as of the last :meth:`dispatch`."""
        return set(self._members)

    # -- the owner's loop ------------------------------------------------------------

    def dispatch(self, timeout: float | None = 0.0) -> int:
        """Handle everything received so far, waiting up to ``timeout`` seconds for the
        first item (None: wait until something comes). Returns the number handled."""
        if self._closed:
            raise BusClosed(f"bus of {self.member.id} is closed")
        if self.clock.now() - self._last_stats >= STATS_EVERY:
            self.publish_stats()
        handled = self._release_delayed()
        self._report_faults()
        wait = timeout
        if self._delayed:
            due = self._delayed[0][0] - self.clock.now()
            wait = max(0.0, due) if wait is None else min(wait, max(0.0, due))
        if handled:
            wait = 0.0
        try:
            item = self._inbox.get(timeout=wait) if wait != 0.0 else self._inbox.get_nowait()
        except queue.Empty:
            return handled + self._release_delayed()
        while True:
            handled += self._handle(item)
            try:
                item = self._inbox.get_nowait()
            except queue.Empty:
                break
        self._report_faults()
        return handled + self._release_delayed()

    def advance_sim(self, sim_time: float) -> int:
        """The owner's sim time is now ``sim_time``: deliver every copy that a fault held
        until then, in the order of their due time, sender and sender's number (the same
        order in every run). Returns the number delivered."""
        self.sim_now = max(self.sim_now, sim_time)
        handled = 0
        while self._delayed_sim and self._delayed_sim[0][0] <= self.sim_now:
            *_, item = heapq.heappop(self._delayed_sim)
            handled += self._deliver(item)
        return handled

    def _report_faults(self) -> None:
        """Publish the counters at once when the faults in force change (the chaos
        controller waits for every member to have a new fault before it goes on)."""
        injector = self.injector
        if injector is None:
            return
        now = tuple(sorted(injector.active))
        if now != self._faults_seen:
            self._faults_seen = now
            self.publish_stats()

    def _release_delayed(self) -> int:
        handled = 0
        now = self.clock.now()
        while self._delayed and self._delayed[0][0] <= now:
            _, _, item = heapq.heappop(self._delayed)
            handled += self._deliver(item)
        return handled

    def _handle(self, item: _Item) -> int:
        if item[0] == "member":
            return self._member_event(item[2], item[1])
        _, sub_id, key, payload, raw = item
        origin = parse_stamp(raw)
        if self.authenticated:
            origin = self._authenticate(key, origin)
        sender = origin.sender
        item = ("msg", sub_id, key, payload, origin)
        sub = self._subs.get(sub_id)
        if sub is not None and not sub.faults:
            return self._deliver(item)
        injector = self.injector
        if injector is None or not injector.in_force:
            return self._deliver(item)
        try:
            rel = self.keys.relative(key)
        except ValueError:
            rel = key
        stamped = origin if origin.seq >= 0 else None
        exempt = LOCKSTEP_KEYS if self.lockstep else ()
        copies = injector.plan(rel, sender, self.clock.now(), stamped, self.lockstep, exempt)
        if not copies:
            self.counters["lost_to_faults"] += 1
            return 0
        handled = 0
        now = self.clock.now()
        for c in copies:
            if c.due_sim is not None:
                if c.due_sim <= self.sim_now:
                    handled += self._deliver(item)
                else:
                    entry = (c.due_sim, sender, key, origin.seq, next(self._seq), item)
                    heapq.heappush(self._delayed_sim, entry)
            elif c.delay <= 0.0:
                handled += self._deliver(item)
            else:
                heapq.heappush(self._delayed, (now + c.delay, next(self._seq), item))
        return handled

    def _authenticate(self, key: str, origin: Origin) -> Origin:
        """The sender of a message on a key only one member may publish on (under the
        fleet's access control, by its certificate) is that member, whatever the
        attachment says; a mismatch is counted (``sender_replaced``)."""
        owner = self._owners.get(key, "")
        if owner == "":
            try:
                owner = self._owners[key] = key_owner(self.keys.relative(key))
            except ValueError:
                owner = self._owners[key] = None
        if owner is None or owner == origin.sender:
            return origin
        self.counters["sender_replaced"] += 1
        return origin._replace(sender=owner)

    def _deliver(self, item: _Item) -> int:
        _, sub_id, key, payload, origin = item
        sub = self._subs.get(sub_id)
        if sub is None:
            return 0
        self.origin = origin
        sender = origin.sender
        if sub.decoder is None:
            self.counters["received"] += 1
            sub.handler(key, payload, sender)
            return 1
        message = sub.decoder.decode(payload)
        if message is None:
            self.counters["dropped_malformed"] += 1
            return 0
        self.counters["received"] += 1
        sub.handler(key, message, sender)
        return 1

    def _member_event(self, key: str, joined: bool) -> int:
        try:
            member = self.keys.member_of(key)
        except ValueError:
            self.counters["dropped_malformed"] += 1
            return 0
        if joined:
            self.token_puts[member] += 1
        if joined and member not in self._members:
            self._members.add(member)
            for cb in self._on_join:
                cb(*member)
        elif not joined and member in self._members:
            self._members.discard(member)
            for cb in self._on_leave:
                cb(*member)
        return 1

    def stats(self, final: bool = False) -> BusStats:
        malformed = {k: n for k, n in self.decode_errors().items() if n}
        return BusStats(
            role=self.member.role,
            id=self.member.id,
            counters=dict(self.counters),
            malformed=malformed,
            final=final,
            faults=tuple(sorted(self.injector.active)) if self.injector else (),
        )

    def publish_stats(self, final: bool = False) -> None:
        """Publish this member's counters on ``stats/<role>/<id>`` (for the record)."""
        self._last_stats = self.clock.now()
        self.publish(self.keys.stats(self.member.role, self.member.id), self.stats(final))

    # -- faults -------------------------------------------------------------------------

    def _on_directive(
        self, key: str, directive: FaultDirective | HealDirective, sender: str
    ) -> None:
        injector = self.injector
        assert injector is not None
        match directive:
            case FaultDirective():
                if injector.apply(directive, self.clock.now()):
                    log.info(
                        "%s: transport fault %s (%s) in force",
                        self.member.id,
                        directive.id,
                        directive.kind,
                    )
            case HealDirective():
                for name in injector.heal(directive.ids):
                    log.info(
                        "%s: transport fault %s healed (%s)",
                        self.member.id,
                        name,
                        dict(injector.counters),
                    )

    # -- closing ------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Release the transport. Idempotent; never hangs."""
        with self._lock:
            if self._closed:
                return
            try:
                self.publish_stats(final=True)
            except Exception:  # the last word is best effort; closing must not fail
                log.debug("%s: could not publish final stats", self.member.id, exc_info=True)
            self._closed = True
        self._close_transport()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_SEP = b"\x1f"


def stamp(sender: bytes, seq: int, sim_time: float) -> bytes:
    """A message's attachment: ``sender``, its number among the sender's messages and the
    sender's sim time, separated by 0x1f."""
    return sender + _SEP + str(seq).encode() + _SEP + repr(sim_time).encode()


def parse_stamp(raw: bytes) -> Origin:
    """The origin of a received message (seq -1: it carried no stamp, only a sender id)."""
    parts = raw.split(_SEP)
    who = parts[0].decode("utf-8", "replace")
    if len(parts) == 3:
        try:
            return Origin(who, int(parts[1]), float(parts[2]))
        except ValueError:
            pass
    return Origin(who, -1, 0.0)
