"""A whole fleet on this machine: N agent processes, the world and the recorder.

The mission is generated: N robots of the first built-in body type in a square arena,
four roaming tasks that every
robot can do (a ``wander`` behavior set each), so the decision cores, the broadcasts and
the world's sensors all work as in a mission. The fleet runs through ``alliance up``, at
time scale 1 (the world keeps real time if it can) or in lockstep (time scale 0: as fast
as the robots keep up), in the topology ``alliance up`` picks unless told. While it runs,
the CPU time and resident memory of every agent are read from /proc. Printed: how long
the fleet took to reach "running" (every agent on the bus), the CPU and memory per agent,
the messages per second recorded, and last the achieved speed, ``fleet rtf: <x>``: sim
seconds per wall second from the world's clock messages, start-up excluded.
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

TASKS = ("roam-a", "roam-b", "roam-c", "roam-d")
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
        'name = "roamed"',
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


def _proc_sample(pid: int) -> tuple[float, float, float] | None:
    """(CPU seconds so far, resident MiB, proportional MiB) of a process. The proportional
    set size counts a page shared by n processes (the interpreter's and Zenoh's libraries,
    mapped by every agent) as 1/n of a page: what one more agent costs the machine."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        ticks = os.sysconf("SC_CLK_TCK")
        cpu = (int(fields[11]) + int(fields[12])) / ticks
        with open(f"/proc/{pid}/status") as f:
            rss = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024
        with open(f"/proc/{pid}/smaps_rollup") as f:
            pss = next(int(line.split()[1]) for line in f if line.startswith("Pss:")) / 1024
    except (OSError, StopIteration, ValueError, IndexError):
        return None
    return cpu, rss, pss


def run(
    robots: int,
    duration: float = 30.0,
    echo: Callable[[str], None] = print,
    time_scale: float = 1.0,
    router: bool | None = None,
) -> float:
    with tempfile.TemporaryDirectory(prefix="alliance-bench-") as tmp:
        d = Path(tmp)
        mission = write_mission(d, robots)
        out = d / "run"
        argv = [sys.executable, "-m", "alliance_app", "up", str(mission), "--out", str(out)]
        argv += ["--knowledge", str(d / "k"), "--time-scale", f"{time_scale:g}"]
        argv += ["--duration", str(duration), "--fleet", f"bench-{os.getpid()}", "--no-report"]
        if router is not None:
            argv.append("--router" if router else "--peer")
        t0 = time.monotonic()
        log = open(d / "up.log", "wb")  # noqa: SIM115
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)
        first: dict[int, tuple[float, float, float]] = {}
        last: dict[int, tuple[float, float, float]] = {}
        t_first = t_last = 0.0
        t_running: float | None = None
        while proc.poll() is None:
            time.sleep(0.5)
            try:
                info = json.loads((out / "fleet.json").read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if info.get("state") != "running":
                continue
            if t_running is None:
                t_running = time.monotonic() - t0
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
        log.close()
        said = (d / "up.log").read_text(errors="replace").splitlines()
        try:
            rec = Record(out)
            clocks = [(e.t, m.sim_time) for e, m in rec.messages(Clock) if isinstance(m, Clock)]
            count = sum(1 for e in rec.entries() if e.kind == "msg")
            span = rec_span(rec)
        except OSError:
            clocks, count, span = [], 0, 1.0
    if len(clocks) < 2 or not last:
        tail = "\n".join(said[-15:])
        raise RuntimeError(f"the fleet did not run (no clock in the record); it said:\n{tail}")
    # from the first step on (the clock at sim 0 is published before time starts)
    moving = [c for c in clocks if c[1] > 0.0] or clocks
    (w0, s0), (w1, s1) = moving[0], moving[-1]
    rtf = (s1 - s0) / max(1e-9, w1 - w0)
    window = max(1e-9, t_last - t_first)
    cpu = [(last[p][0] - first[p][0]) / window for p in last if p in first]
    rss = [last[p][1] for p in last]
    pss = [last[p][2] for p in last]
    mode = "lockstep" if time_scale == 0 else f"time scale {time_scale:g}"
    topology = next((line for line in said if line.startswith("topology:")), "topology: ?")
    echo(f"fleet: {robots} agent processes + world + recorder, {mode}, {duration:.0f} sim s")
    echo(f"  {topology}")
    echo(f"  start-up: {robots} agents running {t_running or 0.0:.1f} s after the launch")
    echo(f"  wall time {wall_total:.1f} s (including start and stop)")
    echo(
        f"  CPU per agent {100 * statistics.mean(cpu):.1f} % of a core"
        f" (max {100 * max(cpu):.1f} %);"
        f" resident memory per agent {statistics.mean(rss):.1f} MiB"
        f" (max {max(rss):.1f} MiB), proportional {statistics.mean(pss):.1f} MiB"
    )
    echo(f"  bus: {count / span:.0f} messages/s recorded ({count} in {span:.1f} s)")
    echo(f"  {s1 - s0:.1f} sim s in {w1 - w0:.1f} wall s once running")
    echo(f"fleet rtf: {rtf:.2f}")
    return rtf


def rec_span(rec: Record) -> float:
    ts = [e.t for e in rec.entries()]
    return max(ts) - min(ts) if len(ts) > 1 else 1.0
