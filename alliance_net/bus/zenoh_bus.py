"""The bus over a real Zenoh session.

Zenoh's callbacks run on Zenoh's threads; here they only copy the sample's key, payload
and attachment (the sender id) onto the owner's queue, and never call Zenoh. A session
belongs to the process that opened it: used after a fork it refuses, since Zenoh
sessions do not survive one (start children with spawn or as fresh interpreters).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import zenoh

from alliance_net.bus.base import Bus, BusClosed, Member
from alliance_net.bus.config import BusConfig
from alliance_net.clock import WALL, Clock
from alliance_net.keys import Keys, key_matches
from alliance_net.schema import DROP_WHEN_CONGESTED, RECORDED_IN_LOCKSTEP

log = logging.getLogger(__name__)


ZENOH_RUNTIME = "(rx: (worker_threads: 8))"
"""The size of Zenoh's receiving pool, unless the environment's ``ZENOH_RUNTIME`` says
otherwise (Zenoh reads it once, when its first session opens).

Zenoh gives every TCP link a 10 s ``SO_LINGER``, fixed when it is built, and closes a link
on a thread of that pool. Closing a link to a peer that cannot be reached (its host's link
down) while data is still unacknowledged blocks that thread in ``close()`` until the data
is delivered or the 10 s pass. Two peers that find each other by gossip at once share a
transport of two links, so a lost peer can hold two threads, and with Zenoh's two by
default nothing at all was received for as long: measured across network namespaces, a
robot on the world's host got no frame for 8.3 to 8.4 s of a 10 s outage of another
host's link, in 3 of 20 runs. Eight threads let a process lose three such peers at once
and go on receiving; the threads are idle otherwise."""


class BusOpenError(RuntimeError):
    """The Zenoh session could not be opened (a bad endpoint, a port in use, ...)."""


def open_session(config: BusConfig) -> zenoh.Session:
    os.environ.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME)
    zc = zenoh.Config()
    for key, value in config.zenoh_settings().items():
        zc.insert_json5(key, value)
    try:
        return zenoh.open(zc)
    except zenoh.ZError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BusOpenError(
            f"cannot open the Zenoh session (listen {', '.join(config.listen)}; "
            f"connect {', '.join(config.connect) or 'none'}): {first}"
        ) from None


def _any_port(config: BusConfig) -> BusConfig | None:
    """``config`` listening on port 0 (any free one) where it names a port; None if it
    names none."""
    listen = tuple(re.sub(r":[1-9][0-9]*$", ":0", e) for e in config.listen)
    if listen == config.listen:
        return None
    return msgspec.structs.replace(config, listen=listen)


def open_when_reachable(
    keys: Keys, member: Member, config: BusConfig, go_on: Callable[[float], bool]
) -> ZenohBus:
    """A bus whose session Zenoh refuses to open while none of its ``connect`` endpoints
    can be reached (a client and its router): try again every second, asking ``go_on``
    (with the seconds since the first try) after each failure; the last
    :class:`BusOpenError` when it says no, or when the failure is of another kind."""
    start = time.monotonic()
    while True:
        try:
            return ZenohBus(keys, member, config)
        except BusOpenError as exc:
            if "Unable to connect" not in str(exc) or not go_on(time.monotonic() - start):
                raise
        time.sleep(1.0)


class ZenohBus(Bus):
    def __init__(
        self,
        keys: Keys,
        member: Member,
        config: BusConfig | None = None,
        clock: Clock = WALL,
    ) -> None:
        self.config = config or BusConfig()
        self._pid = os.getpid()
        try:
            self._session = open_session(self.config)
        except BusOpenError as exc:
            fallback = _any_port(self.config)
            taken = "Address already in use" in str(exc)
            if not (taken and self.config.listen_or_free) or fallback is None:
                raise
            # the port a launcher gave this process was taken meanwhile (by another
            # process of this machine): listen on a free one; the members that were to
            # connect to this one still find it by gossip, through the endpoints it
            # connects to
            log.warning("%s; listening on a free port instead", exc)
            self.config = fallback
            self._session = open_session(fallback)
        self._publishers: dict[str, Any] = {}
        self._handles: list[Any] = []
        super().__init__(keys, member, faults=self.config.faults, clock=clock)
        self.authenticated = bool(self.config.acl)

    def connected(self) -> bool:
        """Whether this session has a link to at least one other peer or router."""
        info = self._session.info
        return bool(list(info.peers_zid()) or list(info.routers_zid()))

    def warn_until_connected(self, first: float = 3.0, every: float = 10.0) -> None:
        """Log a warning if no peer or router is reached within ``first`` wall seconds,
        again every ``every`` seconds while none is, and once when one is (Zenoh keeps
        trying the ``connect`` endpoints meanwhile). Runs in a thread of its own."""

        def watch() -> None:
            start = time.monotonic()
            warned_at = None
            while not self.closed:
                try:
                    reached = self.connected()
                except Exception:  # closed meanwhile
                    return
                if reached:
                    if warned_at is not None:
                        log.warning(
                            "reached the fleet at last (%s)", ", ".join(self.config.connect)
                        )
                    return
                now = time.monotonic()
                due = first if warned_at is None else warned_at + every - start
                if now - start >= due:
                    log.warning(
                        "cannot reach %s after %.0f s; still trying",
                        ", ".join(self.config.connect),
                        now - start,
                    )
                    warned_at = now
                time.sleep(0.25)

        threading.Thread(target=watch, name="zenoh-connect-watch", daemon=True).start()

    @property
    def session(self) -> zenoh.Session:
        self._check_process()
        return self._session

    def _check_process(self) -> None:
        if os.getpid() != self._pid:
            raise BusClosed(
                "this Zenoh session was opened in another process (sessions do not survive"
                " a fork; open a new bus in the child)"
            )

    def _drops(self, key: str) -> bool:
        """Whether a congested link drops this key's messages (see BusConfig.congestion)."""
        if self.config.congestion != "per-key":
            return self.config.congestion == "drop"
        try:
            rel = self.keys.relative(key)
        except ValueError:
            return False
        if self.lockstep and any(key_matches(p, rel) for p in RECORDED_IN_LOCKSTEP):
            return False
        return any(key_matches(p, rel) for p in DROP_WHEN_CONGESTED)

    def _put(self, key: str, payload: bytes, sender: bytes) -> None:
        self._check_process()
        pub = self._publishers.get(key)
        if pub is None:
            congestion = (
                zenoh.CongestionControl.DROP if self._drops(key) else zenoh.CongestionControl.BLOCK
            )
            pub = self._session.declare_publisher(key, congestion_control=congestion)
            self._publishers[key] = pub
        pub.put(payload, attachment=sender)

    def _declare_subscriber(self, key_expr: str, sub_id: int) -> object:
        self._check_process()
        deliver = self._deliver_raw

        def on_sample(sample: zenoh.Sample) -> None:
            attachment = sample.attachment
            deliver(
                sub_id,
                str(sample.key_expr),
                sample.payload.to_bytes(),
                None if attachment is None else attachment.to_bytes(),
            )

        handle = self._session.declare_subscriber(key_expr, on_sample)
        self._handles.append(handle)
        return handle

    def _undeclare(self, handle: object) -> None:
        self._check_process()
        handle.undeclare()  # type: ignore[attr-defined]
        if handle in self._handles:
            self._handles.remove(handle)

    def _declare_token(self, key: str) -> object:
        self._check_process()
        token = self._session.liveliness().declare_token(key)
        self._handles.append(token)
        return token

    def _undeclare_token(self, token: object) -> None:
        self._undeclare(token)

    def _watch_liveliness(self, key_expr: str) -> object:
        self._check_process()
        member = self._deliver_member

        def on_change(sample: zenoh.Sample) -> None:
            member(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        handle = self._session.liveliness().declare_subscriber(key_expr, on_change, history=True)
        self._handles.append(handle)
        return handle

    def _close_transport(self) -> None:
        if os.getpid() != self._pid:
            return  # a forked child must not touch its parent's session
        for h in reversed(self._handles):
            with contextlib.suppress(zenoh.ZError):
                h.undeclare()
        for p in self._publishers.values():
            with contextlib.suppress(zenoh.ZError):
                p.undeclare()
        self._handles.clear()
        self._publishers.clear()
        self._session.close()  # type: ignore[no-untyped-call]
