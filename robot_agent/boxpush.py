"""Behavior sets of the cooperative box pushing mission (seed 001).

R-2: ``push-left`` and ``push-right``. Each is applicable when the opposite end of the box
was pushed last, by the robot itself or, through the broadcast ``pushed`` event, by a
teammate. At the start each R-2 believes the end opposite to it was just pushed. A push
is a fixed time of driving into the box. To push the other end the R-2 changes ends: it
backs up, turns along the box, follows it with its side IRs to the end, backs up a
little, turns into the box and drives in until its finger IRs or bumper touch it.

Genghis-II: ``push`` at its current end only, applicable while teammates push the
opposite end, and ``go-home``, applicable when nobody has pushed the opposite end for a
while: it walks away from the box.
"""

from __future__ import annotations

import math
import random
import zlib
from typing import Any

from robot_agent.behavior import BehaviorSet, Command, Context, behavior

LEFT, RIGHT = "left", "right"


def other(end: str) -> str:
    return RIGHT if end == LEFT else LEFT


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _beliefs(ctx: Context) -> dict[str, Any]:
    """The robot's beliefs about the box, updated from its teammates' push events."""
    s = ctx.shared
    if "last_pushed" not in s:
        start = str(ctx.args.get("end", LEFT))
        s["last_pushed"] = other(start)  # "thinks the opposite end has just been pushed"
        s["at"] = start
        s["last_opposite_push"] = ctx.now
        pose = ctx.frame.pose
        s["push_heading"] = pose.heading if pose is not None else 0.0
    if s.get("events_tick") != ctx.tick:
        s["events_tick"] = ctx.tick
        for _t, _robot, kind, data in ctx.events:
            if kind == "pushed" and data.get("end") in (LEFT, RIGHT):
                s["last_pushed"] = data["end"]
                if data["end"] != s["at"]:
                    s["last_opposite_push"] = ctx.now
                if isinstance(data.get("x"), float) and isinstance(data.get("y"), float):
                    # where the teammate stood to push that end (positioning system)
                    s.setdefault("ends", {})[data["end"]] = (data["x"], data["y"])
    return s


def _touching(ctx: Context) -> bool:
    fingers = [v for k, v in ctx.ir.items() if k.startswith(("finger", "whisker"))]
    bumped = bool(ctx.frame.bump) and ctx.frame.bump[0]
    return bumped or any(v < 0.04 for v in fingers)


class _Push(BehaviorSet):
    """Push a little at one end: drive into the box for ``push_time`` seconds."""

    suppresses = ("avoid-obstacles",)

    def __init__(self, name: str, task: str, args: dict[str, Any]) -> None:
        super().__init__(name, task, args)
        self.end = str(args["end"])
        self.push_time = float(args.get("push_time", 2.0))
        # Real pushes never last exactly as long; the spread lets teammates fall out of step
        # after the simultaneous first push, as the paper's robots did.
        self.jitter = float(args.get("push_jitter", 0.1))
        self.rng = random.Random(zlib.crc32(f"{args.get('robot', '')}/{name}".encode()))
        self.this_push = self.push_time
        self.push_speed = float(args.get("push_speed", 0.1))
        self.phase = "push"
        self.phase_start = 0.0
        self.mark: tuple[float, float] = (0.0, 0.0)
        self.push_from: tuple[float, float] | None = None

    def applicable(self, ctx: Context) -> bool:
        s = _beliefs(ctx)
        return bool(s["last_pushed"] == other(self.end))

    def _enter(self, ctx: Context, phase: str) -> None:
        pose = ctx.frame.pose
        if phase == "push":
            self.this_push = self.push_time * (1.0 + self.rng.uniform(-self.jitter, self.jitter))
            self.push_from = (pose.x, pose.y) if pose is not None else None
        self.phase = phase
        self.phase_start = ctx.now
        if pose is not None:
            self.mark = (pose.x, pose.y)

    def _moved(self, ctx: Context) -> float:
        pose = ctx.frame.pose
        return 0.0 if pose is None else math.dist(self.mark, (pose.x, pose.y))

    def _push(self, ctx: Context) -> Command:
        if ctx.now - self.phase_start < self.this_push:
            return Command.drive(self.push_speed)
        s = ctx.shared
        s["last_pushed"] = self.end
        s["finished"] = self.name  # the push is done: feedback falls for one tick
        data: dict[str, Any] = {"end": self.end}
        if self.push_from is not None:
            s.setdefault("ends", {})[self.end] = self.push_from
            data["x"], data["y"] = self.push_from
        ctx.emit("pushed", data)
        self._enter(ctx, "done")
        return Command.stop()


@behavior("r2-push")
class R2Push(_Push):
    def __init__(self, name: str, task: str, args: dict[str, Any]) -> None:
        super().__init__(name, task, args)
        self.speed = float(args.get("speed", 0.15))
        self.box_length = float(args.get("box_length", 1.2))
        self.seen_box = False
        self.target: tuple[float, float] | None = None
        self.retried = False
        self.lost_since: float | None = None

    def activate(self, ctx: Context) -> None:
        self.seen_box = False
        self.retried = False
        # at its end it first closes in on the box (which may have moved since), then pushes
        self._enter(ctx, "approach" if ctx.shared.get("at") == self.end else "back")

    def _turn_to(self, ctx: Context, target: float, then: str) -> Command:
        pose = ctx.frame.pose
        if pose is None or ctx.now - self.phase_start > 8.0:
            self._enter(ctx, then)
            return Command.stop()
        err = _wrap(target - pose.heading)
        if abs(err) < 0.06:
            self._enter(ctx, then)
            return Command.stop()
        return Command.drive(0.0, max(-1.0, min(1.0, 2.0 * err)))

    def _waypoint(self, ctx: Context) -> tuple[float, float] | None:
        """A point behind the target end, if a push there has been seen (own or teammate's)."""
        known = ctx.shared.get("ends", {}).get(self.end)
        if known is None:
            return None
        h = ctx.shared["push_heading"]
        return (known[0] - 0.3 * math.cos(h), known[1] - 0.3 * math.sin(h))

    def _goto(self, ctx: Context, target: tuple[float, float], then: str) -> Command:
        pose = ctx.frame.pose
        if pose is None or ctx.now - self.phase_start > 25.0:
            self._enter(ctx, then)
            return Command.stop()
        dx, dy = target[0] - pose.x, target[1] - pose.y
        if math.hypot(dx, dy) < 0.06:
            self._enter(ctx, then)
            return Command.stop()
        err = _wrap(math.atan2(dy, dx) - pose.heading)
        v = self.speed if abs(err) < 0.35 else 0.0
        return Command.drive(v, max(-1.0, min(1.0, 2.5 * err)))

    def step(self, ctx: Context) -> Command:
        s = ctx.shared
        along = s["push_heading"] + (math.pi / 2 if self.end == LEFT else -math.pi / 2)
        side = "side:right" if self.end == LEFT else "side:left"  # where the box is
        if self.phase == "back":
            if self._moved(ctx) >= 0.3 or ctx.now - self.phase_start > 4.0:
                self.target = self._waypoint(ctx)
                self._enter(ctx, "turn-out" if self.target is None else "goto")
                return Command.stop()
            return Command.drive(-self.speed)
        if self.phase == "goto" and self.target is not None:
            # the end's place is known from the positioning system: go behind it
            return self._goto(ctx, self.target, "turn-in")
        if self.phase == "turn-out":
            return self._turn_to(ctx, along, "follow")
        if self.phase == "follow":
            sees = [v < 0.5 for k, v in ctx.ir.items() if k.startswith(side)]
            if any(sees):
                self.seen_box = True
            past = self.seen_box and not any(sees)
            if past or self._moved(ctx) > self.box_length + 0.6 or ctx.now - self.phase_start > 15:
                self._enter(ctx, "back-along")
                return Command.stop()
            return Command.drive(self.speed)
        if self.phase == "back-along":
            if self._moved(ctx) >= 0.3 or ctx.now - self.phase_start > 4.0:
                self._enter(ctx, "turn-in")
                return Command.stop()
            return Command.drive(-self.speed)
        if self.phase == "turn-in":
            return self._turn_to(ctx, s["push_heading"], "approach")
        if self.phase == "approach":
            if _touching(ctx):
                s["at"] = self.end
                self.lost_since = None
                self._enter(ctx, "push")
                return Command.stop()
            if self._moved(ctx) > 0.8 or ctx.now - self.phase_start > 8.0:
                # no box where it should be: go behind the end's last known place, once
                self.target = self._waypoint(ctx)
                pose = ctx.frame.pose
                far = (
                    pose is not None
                    and self.target is not None
                    and math.dist(self.target, (pose.x, pose.y)) > 0.3
                )
                if far and not self.retried:
                    self.retried = True
                    self._enter(ctx, "goto")
                    return Command.stop()
                s["at"] = self.end
                self._enter(ctx, "push")
                return Command.stop()
            return Command.drive(self.speed)
        if self.phase == "push":
            if not _touching(ctx):
                if self.lost_since is None:
                    self.lost_since = ctx.now
                elif ctx.now - self.lost_since > 0.5:
                    self.phase_start = -math.inf  # pushing air: this push is over
            else:
                self.lost_since = None
            cmd = self._push(ctx)
            return self._square(ctx, cmd) if self.phase == "push" else cmd
        return Command.stop()

    def _square(self, ctx: Context, cmd: Command) -> Command:
        """Keep both gripper fingers on the box: push square to its face."""
        left = ctx.ir.get("finger:left", math.inf)
        right = ctx.ir.get("finger:right", math.inf)
        if not (math.isfinite(left) and math.isfinite(right)):
            return cmd
        omega = max(-0.3, min(0.3, 3.0 * (left - right)))
        v = (cmd.left + cmd.right) / 2
        return Command.drive(v, omega)


@behavior("genghis-push")
class GenghisPush(_Push):
    """Genghis-II pushes only at its own end, when a teammate pushes the other one."""

    def activate(self, ctx: Context) -> None:
        self._enter(ctx, "push" if _touching(ctx) else "approach")

    def step(self, ctx: Context) -> Command:
        if self.phase == "approach":
            # walk into the box first (it may have moved since the last push)
            if _touching(ctx) or self._moved(ctx) > 1.0 or ctx.now - self.phase_start > 30.0:
                self._enter(ctx, "push")
                return Command.stop()
            return Command.drive(self.push_speed)
        return self._push(ctx) if self.phase == "push" else Command.stop()


@behavior("go-home")
class GoHome(BehaviorSet):
    """Walk away from the box when nobody pushes the opposite end."""

    def __init__(self, name: str, task: str, args: dict[str, Any]) -> None:
        super().__init__(name, task, args)
        self.lonely_after = float(args.get("lonely_after", 20.0))
        self.speed = float(args.get("speed", 0.05))
        self.started = 0.0

    def applicable(self, ctx: Context) -> bool:
        s = _beliefs(ctx)
        return bool(ctx.now - s["last_opposite_push"] > self.lonely_after)

    def activate(self, ctx: Context) -> None:
        self.started = ctx.now

    def step(self, ctx: Context) -> Command:
        # Back away from the box (it cannot turn round safely next to it), then stay.
        if ctx.now - self.started < 40.0:
            return Command.drive(-self.speed)
        return Command.stop()
