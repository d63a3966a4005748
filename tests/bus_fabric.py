"""Fabrics for the bus conformance suite: in-memory peers, or Zenoh peers as processes."""

from __future__ import annotations

import uuid
from typing import Protocol

from alliance_net.bus.base import Member
from alliance_net.bus.config import BusConfig, free_tcp_endpoint
from alliance_net.bus.memory import MemoryHub
from alliance_net.keys import Keys
from alliance_net.testing.peer import LocalPeer, ProcessPeer


class Peer(Protocol):
    kind: str
    member: Member

    def call(self, **cmd: object) -> object: ...
    def pump(self) -> None: ...
    def kill(self) -> None: ...
    def close(self) -> None: ...


class Fabric:
    """Makes the peers of one fleet; closes them all at the end."""

    kind = "abstract"

    def __init__(self) -> None:
        self.keys = Keys(f"test-{uuid.uuid4().hex[:10]}")
        self.peers: list[Peer] = []

    def peer(self, member_id: str, role: str = "agent") -> Peer:
        raise NotImplementedError

    def pump(self) -> None:
        for p in self.peers:
            p.pump()

    def close(self) -> None:
        for p in self.peers:
            p.close()


class MemoryFabric(Fabric):
    kind = "memory"

    def __init__(self) -> None:
        super().__init__()
        self.hub = MemoryHub()

    def peer(self, member_id: str, role: str = "agent") -> Peer:
        p = LocalPeer(self.hub, self.keys, Member(role, member_id))
        self.peers.append(p)
        return p


class ZenohFabric(Fabric):
    kind = "zenoh"

    def __init__(self, lease_ms: int = 1000) -> None:
        super().__init__()
        self.seed = free_tcp_endpoint()
        self.lease_ms = lease_ms

    def config(self) -> BusConfig:
        if not self.peers:  # the first peer listens on the fleet's seed endpoint
            return BusConfig(listen=(self.seed,), lease_ms=self.lease_ms)
        return BusConfig(connect=(self.seed,), lease_ms=self.lease_ms)

    def peer(self, member_id: str, role: str = "agent") -> Peer:
        p = ProcessPeer(self.keys, Member(role, member_id), self.config())
        self.peers.append(p)
        return p
