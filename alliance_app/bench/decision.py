"""Cost of one decision tick of one robot, for fleets of several sizes.

Each teammate holds one task and is heard at ρ = 1 Hz; the robot ticks at 10 Hz with
sensory feedback that changes every few seconds, so need cycles, resets, claims and
their expiry all happen as in a mission. Reported: the median over repetitions of the
mean time per tick, with the hear() calls of that tick counted in, and without.
"""

from __future__ import annotations

import random
import statistics
import time
from collections.abc import Callable

from alliance_net.core.motivation import MotivationCore
from alliance_net.core.params import BehaviorSetParams, RobotParams

SIZES: tuple[tuple[int, int], ...] = ((2, 4), (100, 5), (10, 5))


def make_core(teammates: int, sets: int) -> MotivationCore:
    mates = [f"r{i}" for i in range(1, teammates + 1)]
    behavior_sets = [
        BehaviorSetParams(
            name=f"set{j}",
            task=f"task{j}",
            delta_fast=2.0,
            delta_slow=0.5,
            phi=30.0,
            psi=20.0,
            lambda_=120.0,
        )
        for j in range(sets)
    ]
    return MotivationCore(
        RobotParams(
            robot="r0",
            theta=10.0,
            rho=1.0,
            tau=3.0,
            tasks=[b.task for b in behavior_sets],
            teammates=mates,
            behavior_sets=behavior_sets,
        )
    )


def workload(
    teammates: int, sets: int, ticks: int, seed: int = 1
) -> list[tuple[float, dict[str, bool], list[tuple[str, str]]]]:
    rng = random.Random(seed)
    holds = {f"r{i}": f"task{rng.randrange(sets)}" for i in range(1, teammates + 1)}
    phase = {f"r{i}": rng.randrange(10) for i in range(1, teammates + 1)}
    steps = []
    fb = {f"set{j}": True for j in range(sets)}
    for k in range(ticks):
        if k % 37 == 0:
            fb = {f"set{j}": rng.random() < 0.8 for j in range(sets)}
        heard = [(m, task) for m, task in holds.items() if (k + phase[m]) % 10 == 0]
        steps.append((k * 0.1, dict(fb), heard))
    return steps


def measure(teammates: int, sets: int, ticks: int = 3000, repeats: int = 5) -> tuple[float, float]:
    """(µs per tick with its hear() calls, µs per tick alone)."""
    steps = workload(teammates, sets, ticks)
    with_hear: list[float] = []
    tick_only: list[float] = []
    for _ in range(repeats):
        core = make_core(teammates, sets)
        tick: Callable[..., object] = core.tick
        hear = core.hear
        spent_tick = 0
        t_all = time.perf_counter_ns()
        for now, fb, heard in steps:
            for mate, task in heard:
                hear(mate, task, now)
            t0 = time.perf_counter_ns()
            tick(now, fb)
            spent_tick += time.perf_counter_ns() - t0
        total = time.perf_counter_ns() - t_all
        with_hear.append(total / ticks / 1000.0)
        tick_only.append(spent_tick / ticks / 1000.0)
    return statistics.median(with_hear), statistics.median(tick_only)


def run(echo: Callable[[str], None] = print) -> float:
    echo("decision tick per robot (10 Hz ticks, each teammate heard at 1 Hz)")
    echo(f"{'teammates':>9} {'sets':>4} {'tick+hear us':>13} {'tick us':>8} {'ticks/s':>9}")
    result = 0.0
    for mates, sets in SIZES:
        full, bare = measure(mates, sets)
        echo(f"{mates:9d} {sets:4d} {full:13.1f} {bare:8.1f} {1e6 / full:9.0f}")
        if (mates, sets) == (10, 5):
            result = full
    echo(f"decision tick: {result:.1f} us")
    return result
