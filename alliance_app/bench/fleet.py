"""A whole fleet on this machine: N agent processes, the world and the recorder.

The mission is generated: N robots of the first built-in body type in a square arena,
four patrol tasks that every
robot can do (a ``wander`` behavior set each), so the decision cores, the broadcasts and
the world's sensors all work as in a mission. The fleet runs through ``alliance up`` at
time scale 1 (the world keeps real time if it can); while it runs, the CPU time and
resident memory of every agent are read from /proc. From the record: the achieved
real-time factor (sim seconds per wall second, from the world's clock messages) and the
messages per second on the bus.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from alliance_net.messages import Clock
from alliance_net.record import Record
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES

TASKS = ("patrol-a", "patrol-b", "patrol-c", "patrol-d")
BODY = next(iter(BUILTIN_BODY_TYPES))
"""The robots' body: the first of the built-in catalog (alliance_net/worlds/bodies.toml)."""


def write_mission(directory: Path, robots: int) -> Path:
    side = max(4.0, math.ceil(math.sqrt(robots)) * 1.2)
    per_row = math.ceil(math.sqrt(robots))
    lines = [
        'name = "bench_fleet"',
        "seed = 1",
        "[arena]",
        f"width = {side + 0.6}",
        f"height = {side + 0.6}",
    ]
    for i in range(robots):
        row, col = divmod(i, per_row)
        lines += [
            "[[robots]]",
            f'id = "r{i}"',
            f'body = "{BODY}"',
            f"position = [{0.6 + col * side / per_row:.3f}, {0.6 + row * side / per_row:.3f}]",
            f"heading = {(i * 37) % 360}",
        ]
    lines += [
        "[[objectives]]",
        'kind = "coverage"',
        'name = "patrol"',
        "cell = 0.5",
        "fraction = 1.0",
    ]
    world = directory / "bench_world.toml"
    world.write_text("\n".join(lines) + "\n")
    m = [
        'name = "bench_fleet"',
        f'world = "{world}"',
        "theta = 10.0",
        f'[robot_types."{BODY}"]',
        "rho = 1.0",
        "tau = 3.0",
        'competences = ["avoid-obstacles"]',
    ]
    for task in TASKS:
        m += [
            f'[[robot_types."{BODY}".behavior_sets]]',
            f'name = "{task}"',
            f'task = "{task}"',
            'behavior = "wander"',
            "delta_fast = 2.0",
            "delta_slow = 0.5",
            "phi = 30.0",
            "psi = 20.0",
            "lambda = 60.0",
        ]
    mission = directory / "bench_mission.toml"
    mission.write_text("\n".join(m) + "\n")
    return mission


def _proc_sample(pid: int) -> tuple[float, float] | None:
    """(CPU seconds so far, resident MiB) of a process."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        ticks = os.sysconf("SC_CLK_TCK")
        cpu = (int(fields[11]) + int(fields[12])) / ticks
        with open(f"/proc/{pid}/status") as f:
            rss = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024
    except (OSError, StopIteration, ValueError, IndexError):
        return None
    return cpu, rss


def run(robots: int, duration: float = 30.0, echo: Callable[[str], None] = print) -> float:
    with tempfile.TemporaryDirectory(prefix="alliance-bench-") as tmp:
        d = Path(tmp)
        mission = write_mission(d, robots)
        out = d / "run"
        argv = [sys.executable, "-m", "alliance_app", "up", str(mission), "--out", str(out)]
        argv += ["--knowledge", str(d / "k"), "--time-scale", "1", "--duration", str(duration)]
        argv += ["--fleet", f"bench-{os.getpid()}"]
        t0 = time.monotonic()
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        first: dict[int, tuple[float, float]] = {}
        last: dict[int, tuple[float, float]] = {}
        t_first = t_last = 0.0
        while proc.poll() is None:
            time.sleep(0.5)
            try:
                info = json.loads((out / "fleet.json").read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if info.get("state") != "running":
                continue
            agents = [p["pid"] for p in info["processes"] if p["role"] == "agent"]
            now = time.monotonic()
            for pid in agents:
                s = _proc_sample(pid)
                if s is None:
                    continue
                if pid not in first:
                    first[pid] = s
                    t_first = now
                last[pid] = s
                t_last = now
        wall_total = time.monotonic() - t0
        rec = Record(out)
        clocks = [(e.t, m.sim_time) for e, m in rec.messages(Clock) if isinstance(m, Clock)]
        count = sum(1 for e in rec.entries() if e.kind == "msg")
        span = rec_span(rec)
    if len(clocks) < 2 or not last:
        raise RuntimeError("the fleet did not run (no clock in the record)")
    (w0, s0), (w1, s1) = clocks[0], clocks[-1]
    rtf = (s1 - s0) / (w1 - w0)
    window = max(1e-9, t_last - t_first)
    cpu = [(last[p][0] - first[p][0]) / window for p in last if p in first]
    rss = [last[p][1] for p in last]
    echo(f"fleet: {robots} agent processes + world + recorder, time scale 1, {duration:.0f} sim s")
    echo(f"  wall time {wall_total:.1f} s (including start and stop)")
    echo(
        f"  CPU per agent {100 * statistics.mean(cpu):.1f} % of a core"
        f" (max {100 * max(cpu):.1f} %);"
        f" resident memory per agent {statistics.mean(rss):.1f} MiB"
    )
    echo(f"  bus: {count / span:.0f} messages/s recorded ({count} in {span:.1f} s)")
    echo(f"fleet rtf: {rtf:.2f}")
    return rtf


def rec_span(rec: Record) -> float:
    ts = [e.t for e in rec.entries()]
    return max(ts) - min(ts) if len(ts) > 1 else 1.0
