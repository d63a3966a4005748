"""Clocks: simulated time follows the world and never goes back; wall time is monotonic."""

from __future__ import annotations

import pytest

from alliance_net.bus.base import Member
from alliance_net.bus.memory import MemoryBus, MemoryHub
from alliance_net.clock import SimClock, WallClock
from alliance_net.keys import Keys
from alliance_net.messages import Clock
from alliance_net.testing.fake_clock import FakeClock


def test_sim_clock_follows_clock_messages_and_ignores_stale_ones() -> None:
    hub, keys = MemoryHub(), Keys("clk")
    world = MemoryBus(hub, keys, Member("world", "world"))
    robot = MemoryBus(hub, keys, Member("agent", "r1"))
    clock = SimClock()
    clock.attach(robot)
    for t in (0.1, 0.2, 0.15, 0.3):
        world.publish(keys.clock, Clock(sim_time=t))
    robot.dispatch(0.0)
    assert clock.now() == 0.3
    assert (clock.steps_seen, clock.stale) == (3, 1)


def test_wall_clock_is_monotonic() -> None:
    c = WallClock()
    readings = [c.now() for _ in range(1000)]
    assert readings == sorted(readings)
    assert readings[0] >= 0.0


def test_fake_clock_moves_only_forward() -> None:
    c = FakeClock(5.0)
    c.advance(1.5)
    assert c.now() == 6.5
    with pytest.raises(ValueError):
        c.set(1.0)
    with pytest.raises(ValueError):
        c.advance(-1.0)
