"""Speed of the world simulation with N robots driving and sensing at their default rates.

N robots (of the first built-in body type) in a grid in a square arena sized to the team,
each commanded every sensor
frame: forward, turning away when a front IR sees something near (a crude wanderer, so
the robots collide with walls and each other and every sensor does real work). Frames
are encoded to msgpack as the server would send them; nothing is published. Reported:
physics steps per wall second, the real-time factor (sim seconds per wall second), and
where the time goes.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable

from alliance_net.codec import encode
from alliance_net.messages import ActuatorCommand
from alliance_net.worlds.bodies import BUILTIN_BODY_TYPES
from alliance_net.worlds.spec import world_from_data
from world_server.world import World

BODY = next(iter(BUILTIN_BODY_TYPES))
"""The robots' body: the first of the built-in catalog (alliance_net/worlds/bodies.toml)."""


def make_world(robots: int, seed: int = 1) -> World:
    side = max(4.0, math.ceil(math.sqrt(robots)) * 1.2)
    per_row = math.ceil(math.sqrt(robots))
    rs = []
    for i in range(robots):
        row, col = divmod(i, per_row)
        rs.append(
            {
                "id": f"r{i}",
                "body": BODY,
                "position": [0.6 + col * side / per_row, 0.6 + row * side / per_row],
                "heading": (i * 37) % 360,
            }
        )
    data = {
        "name": "bench",
        "seed": seed,
        "arena": {"width": side + 0.6, "height": side + 0.6},
        "robots": rs,
    }
    return World(world_from_data(data, "<bench>"))


def measure(robots: int, sim_seconds: float) -> dict[str, float]:
    w = make_world(robots)
    rng = random.Random(2)
    names = list(w.robots)
    front = [
        i for i, r in enumerate(w.robots[names[0]].type.sensors.ir) if r.name.startswith("front")
    ]
    physics = sensing = 0.0
    frames = 0
    t_start = time.perf_counter()
    steps = round(sim_seconds / w.dt)
    for _ in range(steps):
        t0 = time.perf_counter()
        w.step()
        t1 = time.perf_counter()
        for f in w.frames_due():
            encode(f)
            frames += 1
            near = any(f.ir[i] < 0.25 for i in front)
            v = 0.2
            turn = 0.15 if near or rng.random() < 0.05 else 0.0
            w.command(ActuatorCommand(robot=f.robot, seq=f.seq, left=v - turn, right=v + turn))
        sensing += time.perf_counter() - t1
        physics += t1 - t0
    wall = time.perf_counter() - t_start
    return {
        "steps_per_s": steps / wall,
        "rtf": sim_seconds / wall,
        "physics_share": physics / wall,
        "sensing_share": sensing / wall,
        "frames_per_s": frames / wall,
    }


def run(
    robots: int, sim_seconds: float | None = None, echo: Callable[[str], None] = print
) -> float:
    sim = sim_seconds if sim_seconds is not None else (20.0 if robots <= 100 else 5.0)
    r = measure(robots, sim)
    echo(f"world: {robots} {BODY} robots, physics step 0.02 s, frames at 10 Hz, {sim:.0f} sim s")
    echo(
        f"  {r['steps_per_s']:.0f} physics steps/s,"
        f" {r['frames_per_s']:.0f} frames/s built and encoded;"
        f" time in physics {100 * r['physics_share']:.0f} %, in sensors and frames"
        f" {100 * r['sensing_share']:.0f} %"
    )
    echo(f"world rtf: {r['rtf']:.2f}")
    return r["rtf"]
