"""The message bus: typed publish/subscribe, membership and fault injection."""

from alliance_net.bus.base import Bus, BusClosed, Member, Subscription
from alliance_net.bus.config import BusConfig, free_tcp_endpoint
from alliance_net.bus.memory import MemoryBus, MemoryHub

__all__ = [
    "Bus",
    "BusClosed",
    "BusConfig",
    "Member",
    "MemoryBus",
    "MemoryHub",
    "Subscription",
    "free_tcp_endpoint",
]
