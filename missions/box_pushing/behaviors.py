"""Behavior sets of the cooperative box pushing mission (Parker, ORNL).

R-2: ``push-left`` and ``push-right``. Each is applicable when the opposite end of the box
was pushed last, by the robot itself or, through the broadcast ``pushed`` event, by a
teammate. At the start each R-2 believes the end opposite to it was just pushed. A push
is a fixed time of driving into the box. To push the other end the R-2 changes ends (see
:class:`R2Push`): it backs out to a lane behind the box, drives along it to behind the other
end, turns into the box and drives in until its finger IRs or bumper touch it.

Genghis-II: ``push`` at its current end only, applicable while teammates push the
opposite end, and ``go-home``, applicable when nobody has pushed the opposite end for a
while: it walks away from the box.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import msgspec

from robot_agent.behavior import BehaviorSet, Blackboard, Command, Context, Step, behavior
from robot_agent.navigation import wrap as _wrap

LEFT, RIGHT = "left", "right"
LATE_START = 2.0
"""A robot whose first tick comes later than this (sim s) started again mid-mission."""


def other(end: str) -> str:
    return RIGHT if end == LEFT else LEFT


class BeliefsArgs(msgspec.Struct, kw_only=True, frozen=True):
    """What the blackboard reads of a robot's arguments (its type's ``defaults.args`` under
    its ``robot_args``)."""

    end: str = LEFT
    """The end of the box the robot starts at, facing into it (``left`` or ``right``)."""
    box_length: float = 1.2
    """The length of the box (m): its pushing spots are 0.3 m less apart."""
    push_heading: float | None = None
    """The direction across the room (degrees, counter-clockwise from +x). None: the heading
    the robot faces at the start (0 for a robot started again mid-mission)."""


class Beliefs(Blackboard):
    """What an R-2 (or Genghis-II) believes about the box, shared by its behavior sets."""

    Args = BeliefsArgs

    def __init__(self) -> None:
        self.last_pushed = LEFT
        """The end pushed last, as far as the robot knows."""
        self.last_pushed_at = -math.inf
        self.at: str | None = None
        """The end the robot stands at (None while it travels)."""
        self.last_opposite_push = 0.0
        """When the end opposite to the robot's was last pushed (Genghis-II's go-home)."""
        self.push_heading = 0.0
        """The direction across the room (radians)."""
        self.ends: dict[str, tuple[float, float]] = {}
        """Where an R-2 stood at the end of the last push at each end (positioning system)."""
        self.start_pose: tuple[str, float, float] | None = None
        """(end, x, y) where the robot started: it faced into that end of the box."""
        self.pushes = 0
        self.own_push: tuple[str, float] | None = None
        """The end this robot itself pushed last, and when it finished (sim s)."""
        self.ends_at: dict[str, float] = {}
        """When each of ``ends`` was learnt (sim s)."""
        self.touch: tuple[float, float] | None = None
        """Where a robot that started mid-mission found itself against the box, before it
        knows which end that is."""
        self.started = 0.0
        self.span = 0.9
        """How far apart the pushing spots of the two ends are (m): from the robot's
        ``box_length`` argument (1.2 m if it has none), used to judge reports of ends."""

    def start(self, ctx: Context[Beliefs]) -> None:
        args: BeliefsArgs = ctx.args
        start = args.end
        self.last_pushed = other(start)  # "thinks the opposite end has just been pushed"
        self.at = start
        self.last_opposite_push = ctx.now
        pose = ctx.frame.pose
        self.started = ctx.now
        self.span = args.box_length - 0.3
        if ctx.now > LATE_START:
            # Started again mid-mission, wherever its body was left: it knows no end. If its
            # own sensors say it faces across the room with the box against its fingers, an
            # end is here, but which one it cannot tell alone (it may have crossed before it
            # stopped): the first teammate's push that it hears tells it (see _heard_end).
            # Until then it claims no end.
            heading = 0.0 if args.push_heading is None else args.push_heading
            self.push_heading = math.radians(heading)
            self.at = None
            facing = pose is not None and abs(_wrap(pose.heading - self.push_heading)) < 0.35
            if facing and pose is not None and _touching(ctx):
                self.touch = (pose.x, pose.y)
            return
        if args.push_heading is not None:  # the direction across the room, degrees
            self.push_heading = math.radians(args.push_heading)
        else:  # or the one it faces at the start (one noisy reading)
            self.push_heading = pose.heading if pose is not None else 0.0
        # "an implicit assumption ... that at the beginning of the mission, the R-2 is facing
        # into a known end of the box": that end's place is where it stands
        if pose is not None:
            self.learn(start, (pose.x, pose.y), ctx.now)
        self.start_pose = None if pose is None else (start, pose.x, pose.y)

    def update(self, ctx: Context[Beliefs]) -> None:
        """Teammates' ``pushed`` events: which end was pushed last, and where it is."""
        for t, _robot, kind, data in ctx.events:
            if kind == "pushed" and data.get("end") in (LEFT, RIGHT):
                if t < self.last_pushed_at:
                    continue  # older than the push it knows of (a late message)
                end = str(data["end"])
                self.last_pushed = end
                self.last_pushed_at = t
                if end != self.at:
                    self.last_opposite_push = ctx.now
                x, y = data.get("x"), data.get("y")
                if isinstance(x, float) and isinstance(y, float):
                    # where the teammate stood to push that end (positioning system)
                    self._heard_end(ctx, end, (x, y))

    def axes(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The push direction and the direction from the right end to the left end."""
        h = self.push_heading
        return (math.cos(h), math.sin(h)), (-math.sin(h), math.cos(h))

    def split(self, p: tuple[float, float]) -> tuple[float, float]:
        """(depth across the room, position along the box) of a point."""
        (hx, hy), (ax, ay) = self.axes()
        return p[0] * hx + p[1] * hy, p[0] * ax + p[1] * ay

    def plausible(self, end: str, p: tuple[float, float], now: float) -> bool:
        """Whether a push of ``end`` that ended at ``p`` fits what the robot knows of the box.

        The box moves only forward, a little at each push, and turns slowly: an end far
        ahead of where it was lately, behind it, or a box suddenly much wider or narrower
        than it is, is a wall, a teammate or a mistaken report, not the box.
        """
        depth, side = self.split(p)
        known = self.ends.get(end)
        if known is not None:
            d0, s0 = self.split(known)
            # (the longer since it last heard of this end, the further the box may have gone)
            ahead = min(3.0, 0.6 + 0.05 * max(0.0, now - self.ends_at.get(end, now)))
            if not (-0.4 < depth - d0 < ahead) or abs(side - s0) > 0.4:
                return False
        mate = self.ends.get(other(end))
        if mate is not None:
            d1, s1 = self.split(mate)
            # the other end may have gone forward since it was learnt, never back: an end
            # far ahead of an old report of the other one is no contradiction
            gone = min(3.0, 0.05 * max(0.0, now - self.ends_at.get(other(end), now)))
            width = (side - s1) if end == LEFT else (s1 - side)
            if not (-0.8 <= depth - d1 <= 0.8 + gone):
                return False
            if not (0.5 * self.span < width < 1.4 * self.span):
                return False
        return True

    def learn(self, end: str, p: tuple[float, float], now: float) -> None:
        self.ends[end] = p
        self.ends_at[end] = now

    def _heard_end(self, ctx: Context[Beliefs], end: str, p: tuple[float, float]) -> None:
        if self.touch is not None and self.start_pose is None:
            # the end it found itself against at its start is the one nearer this report
            _d, side = self.split(p)
            _d0, side0 = self.split(self.touch)
            mine = end if abs(side0 - side) < self.span / 2 else other(end)
            self.start_pose = (mine, *self.touch)
            self.ends, self.ends_at = {mine: self.touch}, {mine: ctx.now}
            self.touch = None
        if self.plausible(end, p, ctx.now):
            self.learn(end, p, ctx.now)

    def known(self) -> bool:
        """Whether the robot knows where any end of the box is."""
        return bool(self.ends)

    def remember(self) -> dict[str, Any] | None:
        """The box as the robot knew it: kept on its own disk across a restart."""
        if self.start_pose is None and not self.ends:
            return None
        return {
            "push_heading": self.push_heading,
            "start_pose": list(self.start_pose) if self.start_pose is not None else None,
            "ends": {e: list(p) for e, p in self.ends.items()},
            "ends_at": dict(self.ends_at),
        }

    def recall(self, memory: dict[str, Any], ctx: Context[Beliefs]) -> None:
        """Started again mid-mission: what it knew before it stopped.

        Where each end's pushing spot lies along the box is its own earlier measure and
        stays true; where the ends are across the room was true when it stopped, and the
        box may have moved since (reports of it are judged by that age, see
        :meth:`plausible`). Which end it stands at it works out from where it is now.
        """
        if ctx.now <= LATE_START:
            return
        try:
            heading = float(memory["push_heading"])
            start = memory["start_pose"]
            ends = {str(e): (float(p[0]), float(p[1])) for e, p in memory["ends"].items()}
            ends_at = {str(e): float(t) for e, t in memory["ends_at"].items()}
        except (KeyError, TypeError, ValueError, IndexError):
            return  # not a memory of this blackboard: start afresh
        self.push_heading = heading
        if start is not None:
            self.start_pose = (str(start[0]), float(start[1]), float(start[2]))
        self.ends = {e: p for e, p in ends.items() if e in (LEFT, RIGHT)}
        self.ends_at = {e: t for e, t in ends_at.items() if e in self.ends}
        self.touch = None
        self.at = None


def _touching(ctx: Context[Beliefs]) -> bool:
    fingers = [v for k, v in ctx.ir.items() if k.startswith(("finger", "whisker"))]
    bumped = bool(ctx.frame.bump) and ctx.frame.bump[0]
    return bumped or any(v < 0.04 for v in fingers)


class PushArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The arguments of a push at one end (``genghis-push``; ``r2-push`` adds its own)."""

    end: str
    """The end this set pushes (``left`` or ``right``)."""
    push_time: float = 2.0
    """How long a push drives into the box (s)."""
    push_jitter: float = 0.1
    """The spread of a push's length, a fraction of ``push_time`` either way. Real pushes
    never last exactly as long; the spread lets teammates fall out of step after the
    simultaneous first push, as the paper's robots did."""
    push_speed: float = 0.1
    """Forward speed while pushing (m/s)."""
    min_give: float = 0.03
    """A push that moved the robot less than this (m) pushed something that did not give."""


class _Push(BehaviorSet):
    """Push a little at one end: drive into the box for ``push_time`` seconds."""

    Args = PushArgs
    args: PushArgs
    suppresses = ("avoid-obstacles",)
    blackboard = Beliefs

    def __init__(self, name: str, task: str, args: PushArgs) -> None:
        super().__init__(name, task, args)
        self.finished = False
        self.this_push = self.args.push_time
        self.phase = "push"
        self.phase_start = 0.0
        self.mark: tuple[float, float] = (0.0, 0.0)
        self.touched = False

    def applicable(self, ctx: Context[Beliefs]) -> bool:
        b = ctx.board
        return b.last_pushed == other(self.args.end)

    def _enter(self, ctx: Context[Beliefs], phase: str) -> None:
        pose = ctx.frame.pose
        if phase == "push":
            self.touched = False
            spread = 1.0 + self.rng.uniform(-self.args.push_jitter, self.args.push_jitter)
            self.this_push = self.args.push_time * spread * self._push_scale(ctx)
        self.phase = phase
        self.phase_start = ctx.now
        if pose is not None:
            self.mark = (pose.x, pose.y)

    def step(self, ctx: Context[Beliefs]) -> Step:
        command = self._command(ctx)
        if self.finished:  # a push is one trial of the task: done when it ends
            self.finished = False
            return Step.done(command)
        return Step.running(command)

    def _command(self, ctx: Context[Beliefs]) -> Command:
        raise NotImplementedError

    def _push_scale(self, ctx: Context[Beliefs]) -> float:
        """How much longer (or shorter) than ``push_time`` this push lasts: 1 here."""
        return 1.0

    def _moved(self, ctx: Context[Beliefs]) -> float:
        pose = ctx.frame.pose
        return 0.0 if pose is None else math.dist(self.mark, (pose.x, pose.y))

    def _push(self, ctx: Context[Beliefs]) -> Command:
        if _touching(ctx):
            self.touched = True
        if ctx.now - self.phase_start < self.this_push:
            return ctx.drive(self.args.push_speed)
        b = ctx.board
        b.last_pushed = self.args.end
        b.last_pushed_at = ctx.now
        b.own_push = (self.args.end, ctx.now)
        b.pushes += 1
        self.finished = True  # the push is done: step() says so, and the set ends
        data: dict[str, Any] = {"end": self.args.end}
        pose = ctx.frame.pose
        if pose is not None and self.touched:
            # Where it stands against the box at the end of its push: the end's place now.
            # A push that never touched the box says nothing of where the end is; nor does
            # one against something that did not give (a wall), or one where the box cannot
            # be (a teammate's body, most often).
            here = (pose.x, pose.y)
            if self._moved(ctx) < self.args.min_give:
                b.ends.pop(self.args.end, None)  # that was no end of the box: forget it
            elif b.plausible(self.args.end, here, ctx.now):
                b.learn(self.args.end, here, ctx.now)
                data["x"], data["y"] = here
        ctx.emit("pushed", data)
        self._enter(ctx, "done")
        return Command.stop()


class R2PushArgs(PushArgs, kw_only=True, frozen=True):
    """The arguments of an R-2's push at one end (with those of any push)."""

    speed: float = 0.15
    """Forward speed closing in on the box (m/s)."""
    travel_speed: float = 0.28
    """Forward speed along the lane behind the box (m/s)."""
    box_length: float = 1.2
    """The length of the box (m)."""
    lane: float | None = None
    """How far behind the box the lane to this end runs (m). None: 0.4 m to the left end,
    0.7 m to the right end."""
    standoff: float = 0.4
    """How far behind this end's spot the route ends (m)."""
    reach: float = 1.0
    """How far it walks in looking for the box before it gives up (m)."""
    first_reach: float = 3.0
    """``reach`` for a robot that has not pushed yet (m)."""
    slack: float = 0.22
    """How far to either side of this end's spot counts as at it (m)."""
    margin: float = 0.08
    """The hysteresis of :meth:`R2Push._near` (m)."""
    settle: float = 1.0
    """Seconds a new answer of :meth:`R2Push._near` must hold before it is taken."""
    align_gain: float = 3.0
    """How much longer a push at the end that lags lasts, per metre of lag."""
    usual_lag: float = 0.13
    """The lag steady alternation leaves (m)."""
    blind_after: float = 20.0
    """How long a robot started mid-mission knowing no end waits to hear of one (s)."""
    where: Literal["any", "here", "far"] = "any"
    """When the set applies: at this end's spot (``here``), away from it (``far``), or both."""
    stuck_after: float = 4.0
    """Seconds with no progress toward the route's next point before it goes round."""
    give_way: float = 3.0
    """Seconds after its own push at the other end during which a robot does not set off to
    cross to this end if a teammate has lately claimed that other end too (within
    ``teammate_within``): that teammate, stopped on its way there or standing there as well,
    is at least as near to this end and takes it. Two robots left at one end (after a cut
    link, a restart) otherwise tied for the crossing again and again, and the draw sent the
    one that had just pushed an end away from it."""
    teammate_within: float = 8.0
    """How lately the teammate's claim must have been heard (s) for ``give_way``."""
    end_tasks: dict[str, str] = msgspec.field(
        default_factory=lambda: {LEFT: "push-left", RIGHT: "push-right"}
    )
    """The task of each end, as the mission names them (what teammates' claims say)."""


@behavior("r2-push")
class R2Push(_Push):
    """An R-2's push at one end, acquiring that end first when it is not there.

    The R-2 knows where it is (its positioning system) and where each end of the box was
    when it, or a teammate, last finished a push there (the ``pushed`` events carry the
    pusher's position). To reach the other end it backs straight out to a lane behind the
    box, drives along the lane to behind that end, turns to face the box and drives in until
    its finger IRs or bumper touch. The lane to the left end and the lane to the right end
    are at different distances behind the box, so two R-2s changing ends at once in opposite
    directions do not meet, and both lanes clear an R-2 standing (alive or dead) at an end.

    While it travels it believes itself at no end (``at`` is None): if the set is stopped on
    the way (its feedback changes because a teammate pushed), the next push, at whichever
    end, starts with the journey from where the robot stands.
    """

    Args = R2PushArgs
    args: R2PushArgs

    def __init__(self, name: str, task: str, args: R2PushArgs) -> None:
        super().__init__(name, task, args)
        default_lane = 0.4 if self.args.end == LEFT else 0.7
        self.lane = default_lane if self.args.lane is None else self.args.lane
        """How far behind the box its lane runs (m)."""
        self.active = False
        self.blocked_since: float | None = None
        self.route: list[tuple[float, float]] = []
        self.best_dist, self.best_at = math.inf, 0.0  # progress toward the route's next point
        self.retried = False
        self.lost_since: float | None = None
        self._near_seen: tuple[int, bool] | None = None
        """(tick, answer) of the last :meth:`_near`."""
        self._near_other_since: float | None = None
        """Since when the position has said the other answer than :meth:`_near`'s."""

    def applicable(self, ctx: Context[Beliefs]) -> bool:
        near = self._near(ctx)  # every tick, so that its hysteresis sees every frame
        if not super().applicable(ctx):
            return False
        b = ctx.board
        if not b.known() and ctx.now - b.started < self.args.blind_after:
            # started mid-mission knowing no end: it waits to hear of one (a teammate's
            # push) before it goes looking, rather than drive off across the room
            return False
        if self.args.where == "any" or self.active:
            return True
        if self.args.where == "far" and self._gives_way(ctx):
            return False
        return near == (self.args.where == "here")

    def _gives_way(self, ctx: Context[Beliefs]) -> bool:
        """Whether this robot has just pushed the other end, which a teammate lately
        claimed too: it leaves the crossing to this end to that teammate for a while
        (:attr:`R2PushArgs.give_way`)."""
        own = ctx.board.own_push
        if own is None or own[0] != other(self.args.end):
            return False
        if ctx.now - own[1] >= self.args.give_way:
            return False
        task = self.args.end_tasks.get(own[0])
        return task is not None and bool(ctx.heard(task, self.args.teammate_within))

    def deactivate(self, ctx: Context[Beliefs], reason: str) -> None:
        self.active = False

    def activate(self, ctx: Context[Beliefs]) -> None:
        self.active = True
        self.retried = False
        self.lost_since = None
        if self._near(ctx):  # (the beliefs exist: applicable() ran this tick)
            # at its end it closes in on the box (which may have moved since), squaring up
            # to its face on the way; it turns to face the box first if it does not
            pose = ctx.frame.pose
            heading = ctx.board.push_heading
            off = math.pi if pose is None else abs(_wrap(pose.heading - heading))
            self._enter(ctx, "approach" if off < 0.3 else "turn-in")
        else:
            self._plan(ctx)

    # -- geometry -------------------------------------------------------------------------

    def _axes(self, ctx: Context[Beliefs]) -> tuple[tuple[float, float], tuple[float, float]]:
        """The push direction and the direction from the right end to the left end."""
        board = ctx.board
        return board.axes()

    def _end_position(self, ctx: Context[Beliefs]) -> tuple[float, float] | None:
        """Where an R-2 stands to push this end.

        Across the room (along the push direction): where the last push at this end ended,
        or at the other end when none has been seen. Along the box: where the R-2 knew the
        end to be at the start, a robot's half width in from the end of the box (pushes at
        an angle and a turning box must not walk the pushing spot toward the middle).
        """
        ends = ctx.board.ends
        lateral = self._lateral(ctx)
        known = ends.get(self.args.end, ends.get(other(self.args.end)))
        if known is None or self.args.end not in lateral:
            return None
        (hx, hy), (ax, ay) = self._axes(ctx)
        depth = known[0] * hx + known[1] * hy
        side = lateral[self.args.end]
        return (depth * hx + side * ax, depth * hy + side * ay)

    def _lateral(self, ctx: Context[Beliefs]) -> dict[str, float]:
        """Each end's pushing spot along the box, from the end the robot started at."""
        start = ctx.board.start_pose
        if start is None:  # started mid-mission: from the last touch of an end it knows of
            known = [(e, p) for e, p in ctx.board.ends.items()]
            if not known:
                return {}
            mine = self.args.end
            end, (x, y) = known[0] if len(known) == 1 else (mine, ctx.board.ends[mine])
        else:
            end, x, y = start
        _h, (ax, ay) = self._axes(ctx)
        side = x * ax + y * ay  # + toward the left end
        span = self.args.box_length - 0.3
        return {end: side, other(end): side - span if end == LEFT else side + span}

    def _push_scale(self, ctx: Context[Beliefs]) -> float:
        """Push longer at the end that lags, shorter at the end that leads.

        The lag is how far this end (where the robot touches the box now) is behind the
        other end (where the last push there ended), across the room, less the lag that
        steady alternation leaves (``usual_lag``: the other end has just been pushed).
        Without it, small differences between pushes add up and the box turns.
        """
        pose = ctx.frame.pose
        mate = ctx.board.ends.get(other(self.args.end))
        if pose is None or mate is None or self.args.align_gain <= 0.0:
            return 1.0
        (hx, hy), _along = self._axes(ctx)
        lag = float((mate[0] - pose.x) * hx + (mate[1] - pose.y) * hy)
        return max(0.5, min(1.6, 1.0 + self.args.align_gain * (lag - self.args.usual_lag)))

    def _near(self, ctx: Context[Beliefs]) -> bool:
        """Whether the robot stands at this end's pushing spot (or just behind it), so it
        can push there without crossing to it.

        The answer has hysteresis (``margin``, metres): the push-here and push-far sets of
        an end ask the same question, and a robot standing on the edge of the spot would
        otherwise see the answer flip with the noise of its positioning system, each flip
        zeroing both sets' motivation through their sensory feedback, so that neither ever
        reached the threshold. And a new answer is taken only once the position has said it
        for ``settle`` seconds running: an R-2 idle where its mean position lay just outside
        the spot (0.3 m to the side, the spot 0.22 m wide each way) was now and then put
        inside by the noise (0.03 m a coordinate), then kept there by the margin for a
        second or so, again and again, and pushed that end 18 s late each time (box_readd
        at seed 201). Each set keeps its own last answer (the here and far sets of an end
        see the same frames, so they answer alike); computed once a tick.
        """
        b = ctx.board
        seen = self._near_seen
        if seen is not None and seen[0] == ctx.tick:
            return seen[1]
        following = seen is not None and seen[0] == ctx.tick - 1  # it answered a tick ago
        was = following and seen is not None and seen[1]  # near a tick ago
        pose, spot = ctx.frame.pose, self._end_position(ctx)
        if pose is None or spot is None:
            near = b.at == self.args.end
        else:
            (hx, hy), (ax, ay) = self._axes(ctx)
            sideways = (pose.x - spot[0]) * ax + (pose.y - spot[1]) * ay
            behind = (spot[0] - pose.x) * hx + (spot[1] - pose.y) * hy
            m = self.args.margin if was else 0.0
            near = abs(sideways) < self.args.slack + m and -0.4 - m < behind < 0.9 + m
        if following and seen is not None and near != seen[1]:
            if self._near_other_since is None:
                self._near_other_since = ctx.now
            if ctx.now - self._near_other_since < self.args.settle - 1e-9:
                near = seen[1]  # not for long enough yet
            else:
                self._near_other_since = None
        else:
            self._near_other_since = None
        self._near_seen = (ctx.tick, near)
        return near

    def _plan(self, ctx: Context[Beliefs]) -> None:
        """The route from where the robot stands to a point behind this end."""
        b = ctx.board
        b.at = None
        pose = ctx.frame.pose
        target = self._end_position(ctx)
        if pose is None or target is None:
            self.route = []
            self._enter(ctx, "turn-in")  # nothing to go by: face the box and drive in
            return
        (hx, hy), _along = self._axes(ctx)
        ends = b.ends
        depth = min([target[0] * hx + target[1] * hy] + [x * hx + y * hy for x, y in ends.values()])
        lane = depth - self.lane

        def on_lane(p: tuple[float, float]) -> tuple[float, float]:
            back = lane - (p[0] * hx + p[1] * hy)
            return (p[0] + back * hx, p[1] + back * hy)

        here = (pose.x, pose.y)
        route = []
        if here[0] * hx + here[1] * hy > lane:
            route.append(on_lane(here))
        route.append(on_lane(target))
        route.append((target[0] - self.args.standoff * hx, target[1] - self.args.standoff * hy))
        self.route = route
        self.best_dist, self.best_at = math.inf, ctx.now
        self._enter(ctx, "route")

    # -- motion ---------------------------------------------------------------------------

    def _turn_to(self, ctx: Context[Beliefs], target: float, then: str) -> Command:
        pose = ctx.frame.pose
        if pose is None or ctx.now - self.phase_start > 8.0:
            self._enter(ctx, then)
            return Command.stop()
        err = _wrap(target - pose.heading)
        if abs(err) < 0.05:
            self._enter(ctx, then)
            return Command.stop()
        return ctx.drive(0.0, max(-1.2, min(1.2, 2.5 * err)))

    def _follow_route(self, ctx: Context[Beliefs]) -> Command:
        pose = ctx.frame.pose
        if pose is None or not self.route:
            self.route = []
            self._enter(ctx, "turn-in")
            return Command.stop()
        if ctx.now - self.phase_start > 30.0:
            self._plan(ctx)  # lost its way: start again from here (λ ends it at the latest)
            return Command.stop()
        tx, ty = self.route[0]
        dx, dy = tx - pose.x, ty - pose.y
        dist = math.hypot(dx, dy)
        if dist < 0.05:
            self.best_dist, self.best_at = math.inf, ctx.now
            self.route.pop(0)
            if not self.route:
                self._enter(ctx, "turn-in")
            return Command.stop()
        err = _wrap(math.atan2(dy, dx) - pose.heading)
        sign = 1.0
        if abs(err) > 1.9:  # the point is behind: back up to it rather than turn round
            err = _wrap(err - math.pi)
            sign = -1.0
        if dist < self.best_dist - 0.02:
            self.best_dist, self.best_at = dist, ctx.now
        elif ctx.now - self.best_at > self.args.stuck_after:
            # no closer for a while (held by a teammate it cannot see, behind it or beside
            # it): near enough is enough, else it goes round
            # (it cannot see behind it: backing up, it goes on to the next point from here)
            self.best_dist, self.best_at = math.inf, ctx.now
            if dist < 0.3 or sign < 0:
                self.route.pop(0)
                if not self.route:
                    self._enter(ctx, "turn-in")
            else:
                self._detour(ctx)
            return Command.stop()
        v = min(self.args.travel_speed, 0.05 + dist) if abs(err) < 0.3 else 0.0
        ahead = min(ctx.ir.get("front:left", math.inf), ctx.ir.get("front:right", math.inf))
        if sign > 0 and v > 0 and ahead < 0.2:
            if len(self.route) == 1:
                # the last leg ends a standoff from the box, so what is this close is no
                # box but a teammate leaving the end: let it go
                return Command.stop()
            # something in the lane (a teammate crossing the other way): the robot bound
            # for the right end goes round behind it; the other waits a little, then too
            if self.blocked_since is None:
                self.blocked_since = ctx.now
            if self.args.end == RIGHT or ctx.now - self.blocked_since > 4.0:
                self._detour(ctx)
                self.blocked_since = None
            return Command.stop()
        self.blocked_since = None
        return ctx.drive(sign * v, max(-1.2, min(1.2, 2.5 * err)))

    def _detour(self, ctx: Context[Beliefs]) -> None:
        """Move the rest of the route (but its last point) 0.4 m further from the box."""
        pose = ctx.frame.pose
        if pose is None:
            return
        (hx, hy), _along = self._axes(ctx)
        d = 0.4
        last = self.route[-1]
        moved = [(x - d * hx, y - d * hy) for x, y in self.route[:-1]]
        self.route = [(pose.x - d * hx, pose.y - d * hy), *moved, last]
        self.best_dist, self.best_at = math.inf, ctx.now

    def _command(self, ctx: Context[Beliefs]) -> Command:
        b = ctx.board
        if self.phase == "route":
            return self._follow_route(ctx)
        if self.phase == "turn-in":
            return self._turn_to(ctx, b.push_heading, "approach")
        if self.phase == "approach":
            if _touching(ctx):
                b.at = self.args.end
                self.lost_since = None
                self._enter(ctx, "push")
                return Command.stop()
            # a robot that has not pushed yet (just started, or started again somewhere
            # behind the box) walks on until it finds the box
            first = not b.pushes
            reach, patience = (self.args.first_reach, 30.0) if first else (self.args.reach, 12.0)
            if self._moved(ctx) > reach or ctx.now - self.phase_start > patience:
                if not self.retried and self._end_position(ctx) is not None:
                    self.retried = True  # no box where it should be: go round again, once
                    self._plan(ctx)
                    return Command.stop()
                b.at = self.args.end  # push where it is; the push ends at once without contact
                self._enter(ctx, "push")
                return Command.stop()
            ahead = min(ctx.ir.get("front:left", math.inf), ctx.ir.get("front:right", math.inf))
            # slow once it sees the box
            v = self.args.travel_speed if ahead > 0.3 else self.args.speed
            return self._square(ctx, ctx.drive(v))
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

    def _square(self, ctx: Context[Beliefs], cmd: Command) -> Command:
        """Keep both gripper fingers on the box: push square to its face."""
        left = ctx.ir.get("finger:left", math.inf)
        right = ctx.ir.get("finger:right", math.inf)
        if not (math.isfinite(left) and math.isfinite(right)):
            return cmd
        omega = max(-0.3, min(0.3, 3.0 * (right - left)))
        pose = ctx.frame.pose
        if pose is not None:  # square up, but never more than ~17 degrees off the push line
            off = _wrap(pose.heading - ctx.board.push_heading)
            if (off > 0.3 and omega > 0) or (off < -0.3 and omega < 0):
                omega = 0.0
        v = (cmd.left + cmd.right) / 2
        return ctx.drive(v, omega)


@behavior("genghis-push")
class GenghisPush(_Push):
    """Genghis-II pushes only at its own end, when a teammate pushes the other one."""

    def activate(self, ctx: Context[Beliefs]) -> None:
        self._enter(ctx, "push" if _touching(ctx) else "approach")

    def _command(self, ctx: Context[Beliefs]) -> Command:
        if self.phase == "approach":
            # walk into the box first (it may have moved since the last push)
            if _touching(ctx) or self._moved(ctx) > 1.0 or ctx.now - self.phase_start > 30.0:
                self._enter(ctx, "push")
                return Command.stop()
            return ctx.drive(self.args.push_speed)
        return self._push(ctx) if self.phase == "push" else Command.stop()


class GoHomeArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The arguments of Genghis-II's ``go-home``."""

    lonely_after: float = 20.0
    """Seconds with no push at the opposite end after which it goes home."""
    speed: float = 0.05
    """How fast it backs away from the box (m/s)."""


@behavior("go-home")
class GoHome(BehaviorSet):
    """Walk away from the box when nobody pushes the opposite end."""

    Args = GoHomeArgs
    args: GoHomeArgs
    blackboard = Beliefs

    def __init__(self, name: str, task: str, args: GoHomeArgs) -> None:
        super().__init__(name, task, args)
        self.started = 0.0

    def applicable(self, ctx: Context[Beliefs]) -> bool:
        b = ctx.board
        return ctx.now - b.last_opposite_push > self.args.lonely_after

    def activate(self, ctx: Context[Beliefs]) -> None:
        self.started = ctx.now

    def step(self, ctx: Context[Beliefs]) -> Step:
        # Back away from the box (it cannot turn round safely next to it), then stay.
        if ctx.now - self.started < 40.0:
            return Step.running(ctx.drive(-self.args.speed))
        return Step.running(Command.stop())
