"""Clocks: wall time is monotonic; the fake one moves only forward, and only when told."""

from __future__ import annotations

import pytest

from alliance_net.clock import Clock, WallClock
from alliance_net.testing.fake_clock import FakeClock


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


def test_both_clocks_satisfy_the_protocol() -> None:
    clocks: list[Clock] = [WallClock(), FakeClock()]
    for c in clocks:
        before = c.now()
        c.sleep(0.001)
        assert c.now() >= before + 0.001 - 1e-9
