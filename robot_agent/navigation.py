"""Moving a differential-drive robot about: the small pieces every mission's behaviors
share (angles, the pose, steering to a point, turning to a heading, following a wall)."""

from __future__ import annotations

import math
from typing import Any

from robot_agent.behavior import Command, Context

STUCK_AFTER = 8.0
"""Sim seconds without headway after which a robot on its way backs off and tries again."""


class Headway:
    """Whether a robot is getting anywhere: stuck once it has moved less than 5 cm in the
    last ``after`` sim seconds (asked once a tick; it then starts watching afresh)."""

    def __init__(self, after: float) -> None:
        self.after = after
        self.track: list[tuple[float, tuple[float, float]]] = []

    def stuck(self, now: float, here: tuple[float, float]) -> bool:
        self.track.append((now, here))
        while self.track and now - self.track[0][0] > self.after:
            self.track.pop(0)
        t0, p0 = self.track[0]
        if now - t0 < self.after * 0.9 or math.dist(p0, here) > 0.05:
            return False
        self.track.clear()
        return True

    def clear(self) -> None:
        self.track.clear()


class Extent:
    """The extremes of the positions a robot has been at."""

    def __init__(self) -> None:
        self.lo = [math.inf, math.inf]
        self.hi = [-math.inf, -math.inf]

    def see(self, x: float, y: float) -> None:
        self.lo = [min(self.lo[0], x), min(self.lo[1], y)]
        self.hi = [max(self.hi[0], x), max(self.hi[1], y)]

    def near_every_wall(self, room: tuple[float, float, float, float], within: float) -> bool:
        """Whether the positions came within ``within`` m of each wall of ``room``
        (x0, y0, x1, y1)."""
        x0, y0, x1, y1 = room
        lo, hi = self.lo, self.hi
        return (
            lo[0] < x0 + within
            and lo[1] < y0 + within
            and hi[0] > x1 - within
            and (hi[1] > y1 - within)
        )


def wrap(a: float) -> float:
    """An angle in [-π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def pose_of(ctx: Context[Any]) -> tuple[float, float, float] | None:
    """The robot's (x, y, heading) from its frame; None when it has no position fix."""
    p = ctx.frame.pose
    return None if p is None else (p.x, p.y, p.heading)


def steer(ctx: Context[Any], target: tuple[float, float], speed: float) -> Command:
    """Turn toward ``target`` and drive to it (turning in place when far off course)."""
    pose = pose_of(ctx)
    if pose is None:
        return Command.stop()
    x, y, h = pose
    err = wrap(math.atan2(target[1] - y, target[0] - x) - h)
    if abs(err) > 0.6:
        return ctx.drive(0.0, math.copysign(1.2, err))
    return ctx.drive(speed, max(-1.5, min(1.5, 2.5 * err)))


def turn_to(ctx: Context[Any], heading: float) -> tuple[Command, bool]:
    """Turn in place to a heading; (command, whether it is there)."""
    pose = pose_of(ctx)
    if pose is None:
        return Command.stop(), False
    err = wrap(heading - pose[2])
    if abs(err) < 0.08:
        return Command.stop(), True
    return ctx.drive(0.0, max(-1.2, min(1.2, 3.0 * err))), False


class Navigator:
    """Go to a point round what stands in the way.

    With something close ahead it veers away for ``detour`` s before heading for the point
    again, so that steering and obstacle avoidance do not undo each other; a detour begun
    soon after the last one veers the same way, so that the robot goes round a cluster
    (a pile of objects, a crowd at the goal) instead of bouncing between its sides. Points to keep
    clear of (another pile) are passed on the room's side, by a waypoint ``around`` m
    beyond them."""

    def __init__(
        self, detour: float = 2.0, close: float = 0.0, around: float = 0.9, blocked: float = 0.3
    ) -> None:
        self.detour = detour
        self.close = close
        self.blocked = blocked
        """Something nearer than this ahead (m, as the forward IRs read) is in the way."""
        """Within this distance of the point, no detours (what is near is the point's)."""
        self.around = around
        self.until = -math.inf
        self.turn = 0.0
        self.detour_speed = 0.6
        self.headway = Headway(STUCK_AFTER)

    def go(
        self,
        ctx: Context[Any],
        target: tuple[float, float],
        speed: float,
        keep_clear: tuple[tuple[float, float], ...] = (),
    ) -> Command:
        pose = pose_of(ctx)
        if pose is None:
            return Command.stop()
        here = (pose[0], pose[1])
        for c in keep_clear:
            if _passes_near(here, target, c, 0.7) and math.dist(here, c) > 0.5:
                via = (c[0], c[1] + self.around)
                if math.dist(here, via) > 0.3:
                    target = via
                break
        if ctx.now < self.until:
            return ctx.drive(self.detour_speed * speed, self.turn)
        if self._stuck(ctx, here):
            # no headway for a while (wedged against a teammate or a pile): back off,
            # turning, then try again
            self.turn = -self.turn if self.turn else 1.0
            self.until = ctx.now + self.detour
            self.detour_speed = -0.5
            return ctx.drive(-0.5 * speed, self.turn)
        err = wrap(math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2])
        left, right = ctx.ahead("left"), ctx.ahead("right")
        near = min(left, right)
        far = math.dist(here, target) > max(near + 0.15, self.close)
        ahead_blocked = near < self.blocked and far
        if ahead_blocked and abs(err) < 0.6:  # (far off course it turns in place first)
            if ctx.now - self.until > 8.0:
                self.turn = -1.0 if left < right else 1.0
            self.until = ctx.now + self.detour
            self.detour_speed = 0.6
            return ctx.drive(0.0, self.turn)
        return steer(ctx, target, speed)

    def _stuck(self, ctx: Context[Any], here: tuple[float, float]) -> bool:
        return self.headway.stuck(ctx.now, here)


def _passes_near(
    a: tuple[float, float], b: tuple[float, float], c: tuple[float, float], r: float
) -> bool:
    """Whether the segment a→b passes within r of c."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    n = dx * dx + dy * dy
    t = 0.0 if n == 0 else max(0.0, min(1.0, ((c[0] - ax) * dx + (c[1] - ay) * dy) / n))
    return math.dist((ax + t * dx, ay + t * dy), c) < r
