"""Transport faults as each receiving process applies them (pure logic, no I/O).

Every process of a fleet subscribes to the fleet's chaos key and feeds the directives it
receives to its :class:`FaultInjector`; for every message it then receives, the injector
says how many copies to deliver and after what delay (none: the message is lost).

- ``drop``: lose a message with probability p, independently or in bursts (a Gilbert
  chain whose long-run loss rate is still p, with ``burst`` the chance that a loss is
  followed by another).
- ``delay``: add ``delay`` ± ``jitter`` seconds.
- ``duplicate``: with probability p deliver a second copy.
- ``reorder``: with probability p hold a message back up to ``delay`` seconds, so later
  ones overtake it.
- ``partition``: members in different ``groups`` cannot hear each other.

A directive lives ``lifetime`` seconds from its last receipt (the controller renews it by
sending it again), so a fault whose controller died heals by itself. Applying the same
directive twice changes nothing but its expiry; healing is idempotent; everything is
counted.

Replay. A message stamped by its sender (an :class:`Origin`: sender, the sender's message
number, the sim time it was sent at) gets decisions that are a function of the directive's
seed, the receiver, the sender and that number alone, whatever the order in which
messages from several senders happen to arrive; a bursty drop keeps its state per link
(sender and key) as a chain over the sender's message numbers from its first, stepped
also over numbers that never arrived (sent before this receiver started, or lost by the
transport, say to a stopped process), so that its state at a message depends on that
message's number alone. Delays of such a message count from its
sending sim time when the directive's time is sim seconds (``time = "sim"``, or ``"auto"``
in a lockstep world), so a delayed message is due at a sim time fixed by the scenario.
An unstamped message falls back to a generator seeded by the directive's seed, the
receiver and the directive id.
"""

from __future__ import annotations

import hashlib
import random
import zlib
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

from alliance_net.keys import key_matches
from alliance_net.messages import FaultDirective

EXEMPT = "chaos/**"
"""Keys no fault ever touches: the directives themselves, so a heal always gets through."""


class Origin(NamedTuple):
    """Who sent a message, its number among that sender's messages on its key, and when
    (the sender's sim time)."""

    sender: str
    seq: int
    sim_time: float


class Copy(NamedTuple):
    """One copy of a received message to deliver: after ``delay`` wall seconds, or, when
    ``due_sim`` is set, once the receiver's sim time reaches it."""

    delay: float
    due_sim: float | None = None


@dataclass
class _Active:
    directive: FaultDirective
    expires: float
    rng: random.Random
    losing: bool = False  # burst state of a drop directive (unstamped messages)
    links: dict[tuple[str, str], tuple[int, bool]] = field(default_factory=dict)
    """Burst state per (sender, key) for stamped messages: (the last message number the
    chain has stepped to, whether that one was lost)."""
    groups: dict[str, int] = field(default_factory=dict)


class FaultInjector:
    """The faults in force at one receiving member, and their effect on each message."""

    def __init__(self, me: str) -> None:
        self.me = me
        self._active: dict[str, _Active] = {}
        self.counters: Counter[str] = Counter()

    @property
    def in_force(self) -> bool:
        """Whether any fault is in force (a message can skip :meth:`route` when not)."""
        return bool(self._active)

    @property
    def active(self) -> dict[str, FaultDirective]:
        return {k: a.directive for k, a in self._active.items()}

    def apply(self, directive: FaultDirective, now: float) -> bool:
        """Put a directive in force (or renew it). True when it was not in force before."""
        expires = now + directive.lifetime
        current = self._active.get(directive.id)
        if current is not None and current.directive == directive:
            current.expires = expires
            self.counters["renewed"] += 1
            return False
        seed = zlib.crc32(f"{directive.seed}/{self.me}/{directive.id}".encode())
        groups = {m: i for i, g in enumerate(directive.groups) for m in g}
        self._active[directive.id] = _Active(directive, expires, random.Random(seed), groups=groups)
        self.counters["applied"] += 1
        return current is None

    def heal(self, ids: Iterable[str] = ()) -> list[str]:
        """Undo the named faults (all when ``ids`` is empty); returns those undone."""
        names = list(ids) or list(self._active)
        healed = [n for n in names if self._active.pop(n, None) is not None]
        self.counters["healed"] += len(healed)
        return healed

    def expire(self, now: float) -> list[str]:
        """Heal every fault whose lifetime ran out."""
        gone = [n for n, a in self._active.items() if now >= a.expires]
        for n in gone:
            del self._active[n]
        self.counters["expired"] += len(gone)
        return gone

    def route(self, key: str, sender: str, now: float) -> tuple[float, ...]:
        """Delays (wall s) of the copies of one unstamped message; empty: it is lost."""
        return tuple(c.delay for c in self.plan(key, sender, now))

    def plan(
        self,
        key: str,
        sender: str,
        now: float,
        origin: Origin | None = None,
        lockstep: bool = False,
        exempt: tuple[str, ...] = (),
    ) -> tuple[Copy, ...]:
        """The copies of one received message to deliver; empty means it is lost.

        ``key`` is relative to the fleet prefix; ``sender`` the member id that sent it;
        ``now`` the receiver's wall time (for expiry); ``origin`` the sender's stamp.
        ``exempt``: more key patterns no fault touches here.
        """
        if not self._active:
            return (Copy(0.0),)
        if any(now >= a.expires for a in self._active.values()):
            self.expire(now)
        if key_matches(EXEMPT, key) or any(key_matches(p, key) for p in exempt):
            return (Copy(0.0),)
        copies = [0.0]
        sim = False
        for a in self._active.values():
            d = a.directive
            scope = d.scope
            if scope.senders and sender not in scope.senders:
                continue
            if scope.receivers and self.me not in scope.receivers:
                continue
            if not key_matches(scope.keys, key):
                continue
            if origin is not None and origin.sim_time < d.from_sim:
                continue  # sent before the fault began
            draw = self._draws(a, key, sender, origin)
            copies = self._one(a, sender, copies, draw)
            if not copies:
                return ()
            if d.kind in ("delay", "reorder") and origin is not None:
                sim = sim or d.time == "sim" or (d.time == "auto" and lockstep)
        if copies == [0.0]:
            self.counters["passed"] += 1
        if sim and origin is not None:
            return tuple(Copy(0.0, origin.sim_time + c) for c in copies)
        return tuple(Copy(c) for c in copies)

    def _draws(self, a: _Active, key: str, sender: str, origin: Origin | None) -> _Draws:
        if origin is None:
            return _Draws(a.rng.random, None)
        link = f"{a.directive.seed}/{a.directive.id}/{self.me}/{origin.sender}/{key}"
        n = 0

        def draw() -> float:
            nonlocal n
            n += 1
            return _hashed(f"{link}/{origin.seq}/{n}")

        def first(seq: int) -> float:
            """The first draw of message number ``seq`` on this link."""
            return _hashed(f"{link}/{seq}/1")

        return _Draws(draw, (origin.sender, key), origin.seq, first)

    def _one(self, a: _Active, sender: str, copies: list[float], draws: _Draws) -> list[float]:
        d = a.directive
        rng = draws
        kind = d.kind
        if kind == "partition":
            mine, theirs = a.groups.get(self.me), a.groups.get(sender)
            if mine is not None and theirs is not None and mine != theirs:
                self.counters["partitioned"] += 1
                return []
            return copies
        if kind == "drop":
            p, burst = d.probability, d.burst
            if burst > 0.0:
                # Gilbert chain: P(loss | last lost) = burst; P(loss | last passed) = q,
                # with q chosen so that the long-run loss rate is p.
                q = min(1.0, p * (1.0 - burst) / (1.0 - p)) if p < 1.0 else 1.0
                link, seq = draws.link, draws.seq
                if link is None:
                    a.losing = rng.random() < (burst if a.losing else q)
                    lost = a.losing
                else:
                    # (from the sender's first number, whenever this receiver came in)
                    last, losing = a.links.get(link, (0, False))
                    if seq == last:  # the same message again (a duplicate): the same fate
                        lost = losing
                    else:
                        if not last < seq <= last + MAX_CATCH_UP:
                            last, losing = 0, False  # numbering began again (a new sender)
                            if seq > MAX_CATCH_UP:
                                last = seq - 1
                        for skipped in range(last + 1, seq):  # numbers that never came
                            losing = draws.first(skipped) < (burst if losing else q)
                        lost = rng.random() < (burst if losing else q)
                        a.links[link] = (seq, lost)
            else:
                lost = rng.random() < p
            if lost:
                self.counters["dropped"] += 1
                return []
            return copies
        if kind == "delay":
            self.counters["delayed"] += 1
            return [max(0.0, c + d.delay + rng.uniform(-d.jitter, d.jitter)) for c in copies]
        if kind == "reorder":
            if rng.random() < d.probability:
                self.counters["reordered"] += 1
                return [c + rng.uniform(0.0, d.delay) for c in copies]
            return copies
        # duplicate
        if rng.random() < d.probability:
            self.counters["duplicated"] += 1
            return [*copies, *copies]
        return copies


MAX_CATCH_UP = 100_000
"""A jump in a link's numbering larger than this starts its burst chain afresh."""


def _hashed(text: str) -> float:
    h = hashlib.blake2b(text.encode(), digest_size=8).digest()
    return int.from_bytes(h, "big") / 2.0**64


class _Draws:
    """The random numbers of one message's decisions, and the link whose burst state a drop
    follows (None: the directive's one state, for unstamped messages)."""

    __slots__ = ("first", "link", "random", "seq")

    def __init__(
        self,
        draw: Callable[[], float],
        link: tuple[str, str] | None,
        seq: int = 0,
        first: Callable[[int], float] | None = None,
    ) -> None:
        self.random = draw
        self.link = link
        self.seq = seq
        self.first = first or (lambda _seq: draw())

    def uniform(self, a: float, b: float) -> float:
        return a + (b - a) * self.random()
