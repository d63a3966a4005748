"""Behavior sets of the cooperative baton passing mission (the baton passing paper).

Every robot knows the layout (its map: the barriers, their openings and docking stations,
the start and the bin) and has one behavior set per bay, ``relay-bay`` with ``bay = k``:
*operate in bay k*. A robot operating a bay announces it (``A bay``) every ``announce``
sim seconds and moves every baton it gets one barrier further:

- in the first bay it fetches batons from the human at the start (an ``ask`` event while
  it stands in the start area, gripper open);
- in another bay it waits on its side of the previous barrier's dock, and takes a baton
  offered there (``D dock height``): it drives at the dock until the baton breaks its
  beam, closes its gripper and says ``G dock``; the giver opens and says ``R dock``;
- with a baton it decides at the barrier ahead: if a teammate announced the next bay in
  the last ``recent`` sim seconds it docks and offers the baton (``D``) at the other
  grasp height than its own; otherwise it carries the baton round the barrier through
  the opening (``around barrier``) and decides again at the next one; in the last bay it
  drops the baton in the bin.

Its sensory feedback: a robot standing in bay k finds bay k to need operating unless a
teammate announced it recently; a robot elsewhere (a spare) finds it so only once no
robot announced bay k for ``spare_after`` sim seconds, and only for the nearest such bay.
A set is done each time its robot has passed a baton on and is back in its bay, so that
its motivation starts again and its trace shows each baton.

Nothing waits for ever. A giver with no ``G`` after ``grasp_timeout`` goes round the
barrier itself. A receiver with no ``R`` after ``release_timeout`` backs off anyway; if
the baton will not come (the giver died holding it), it lets go after ``STUCK_AFTER``
without headway. A taker that misses the baton tries again a few centimetres to either
side, up to ``TRIES`` times.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, TypeAlias

import msgspec

from robot_agent.behavior import (
    BehaviorSet,
    Blackboard,
    Command,
    Context,
    Step,
    behavior,
    typed_args,
)
from robot_agent.navigation import Navigator, pose_of, steer, turn_to, wrap

TRIES = 5
"""Approaches a taker makes at one offer (at lateral offsets of 0, ±5 and ±10 cm)."""
OFFSETS = (0.0, 0.05, -0.05, 0.1, -0.1)
STUCK_AFTER = 8.0
"""Sim seconds without headway after which a robot backing off with a baton that will not
come lets it go."""
OFFER_FRESH = 5.0
"""Sim seconds an offer (D) stays live after it was last heard (a giver repeats it every
``offer_every``)."""
ASK_EVERY = 2.0
"""Sim seconds between two asks of the human at the start."""
ARRIVED = 0.1
"""Within this distance (m) of a route's last point the robot is there."""
PASSED = 0.15
"""Within this distance (m) of a route's intermediate point the robot goes on to the next
(the points before and after an opening must be met closely, or the robot cuts the corner
into the barrier's end)."""
GATE = 0.7
"""How far (m) before and after a barrier a route lines up with its opening."""
YIELD = 8.0
"""Sim seconds a robot that gave way at an opening waits aside before it tries again."""


Numbers: TypeAlias = float | str | tuple[float, ...]
"""A list of numbers as a mission file gives it: a TOML list (``[3.0, 6.0]``), or as
before typed arguments, a string of comma-separated numbers (``"3.0,6.0"``) or one
number."""


def _floats(value: Numbers) -> list[float]:
    """The numbers of a :data:`Numbers` value (a ValueError if a part is not a number)."""
    if isinstance(value, (int, float)):
        return [float(value)]
    if isinstance(value, str):
        return [float(v) for v in value.split(",") if v.strip()]
    return [float(v) for v in value]


def _unmapped_ahead(ctx: Context[Relay], layout: Layout) -> float:
    """The nearest thing within 25° of the heading that the map does not explain (a robot,
    not a wall or a fence): an IR reading 15 cm or more short of where the map says its ray
    meets a wall."""
    pose = pose_of(ctx)
    if pose is None:
        return math.inf
    x, y, h = pose
    near = math.inf
    for r in ctx.body.sensors.ir:
        angle = (r.angle + 180.0) % 360.0 - 180.0  # a ring's 337.5° is -22.5°
        reading = ctx.ir.get(r.name, math.inf)
        if abs(angle) > 25.0 or reading == math.inf:
            continue
        ch, sh = math.cos(h), math.sin(h)
        ox, oy = x + r.offset[0] * ch - r.offset[1] * sh, y + r.offset[0] * sh + r.offset[1] * ch
        a = h + math.radians(angle)
        if reading < layout.wall_distance((ox, oy), a) - 0.15:
            near = min(near, reading)
    return near


class LayoutArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The map as the mission file gives it (the :class:`Relay` blackboard's ``Args``: the
    robot type's ``defaults.args`` under the robot's ``robot_args``)."""

    barriers: Numbers = (3.0, 6.0)
    """The x (m) of each barrier, a vertical fence across the room, from the start's side."""
    openings: Numbers = (3.55, 3.55)
    """The y (m) of the centre of each barrier's opening (one per barrier)."""
    docks: Numbers = (1.5, 1.5)
    """The y (m) of each barrier's docking station (one per barrier)."""
    fence: float = 0.05
    """How thick a barrier is (m)."""
    opening_width: float = 0.9
    """How wide an opening is (m)."""
    start_x: float = 0.6
    start_y: float = 1.5
    """Where the human hands out batons (m)."""
    bin_x: float = 8.5
    bin_y: float = 1.5
    """The bin (m)."""
    room_x1: float = 9.0
    room_y1: float = 4.0
    """The far corner of the room (m; the near one is the origin)."""

    def __post_init__(self) -> None:
        # checked when the mission is loaded, not when a robot first draws its map
        counts: list[int] = []
        for name in ("barriers", "openings", "docks"):
            value = getattr(self, name)
            try:
                counts.append(len(_floats(value)))
            except ValueError:
                raise ValueError(
                    f"{name}: numbers (a list, or separated by commas), not {value!r}"
                ) from None
        if len(set(counts)) > 1:
            raise ValueError(
                "barriers, openings and docks must name as many barriers "
                f"(they name {counts[0]}, {counts[1]} and {counts[2]})"
            )


class Layout:
    """The map every robot is given: the barriers (vertical fences at x), each with an
    opening at one end (centred at y) and a dock (at y), the start and the bin."""

    def __init__(self, args: LayoutArgs | Mapping[str, Any]) -> None:
        """``args``: the map's arguments (a plain dict is read as a :class:`LayoutArgs`,
        its missing keys at their defaults)."""
        a: LayoutArgs = typed_args(LayoutArgs, args) if isinstance(args, Mapping) else args
        self.barriers = _floats(a.barriers)
        n = len(self.barriers)
        self.openings = _floats(a.openings)
        self.docks = _floats(a.docks)
        if len(self.openings) != n or len(self.docks) != n:
            raise ValueError("barriers, openings and docks must name as many barriers")
        self.fence = a.fence
        self.start = (a.start_x, a.start_y)
        self.bin = (a.bin_x, a.bin_y)
        self.opening = a.opening_width
        self.room = (a.room_x1, a.room_y1)

    def wall_distance(self, p: tuple[float, float], angle: float) -> float:
        """How far from ``p`` a ray at ``angle`` meets the room's walls or a barrier (not in
        its opening), by the map."""
        dx, dy = math.cos(angle), math.sin(angle)
        best = math.inf
        w, h = self.room
        for wall, d, origin in ((0.0, dx, p[0]), (w, dx, p[0]), (0.0, dy, p[1]), (h, dy, p[1])):
            if abs(d) > 1e-9 and (t := (wall - origin) / d) > 0:
                best = min(best, t)
        for x, oy in zip(self.barriers, self.openings, strict=True):
            if (
                abs(dx) < 1e-9
                or (t := (x - self.fence / 2 * math.copysign(1, dx) - p[0]) / dx) <= 0
            ):
                continue
            yy = p[1] + t * dy
            if abs(yy - oy) > self.opening / 2:
                best = min(best, t)
        return best

    @property
    def bays(self) -> int:
        return len(self.barriers) + 1

    def bay_of(self, x: float) -> int:
        """The bay (1 = the start's) that x lies in."""
        return 1 + sum(1 for b in self.barriers if x > b)

    def give_pose(self, barrier: int, half: float) -> tuple[float, float]:
        """Where a giver stands (facing +x) before it docks at ``barrier`` (1-based)."""
        return (self.barriers[barrier - 1] - self.fence / 2 - half - 0.15, self.docks[barrier - 1])

    def take_pose(self, barrier: int, half: float) -> tuple[float, float]:
        """Where a taker waits (facing -x) on the far side of ``barrier``'s dock."""
        return (self.barriers[barrier - 1] + self.fence / 2 + half + 0.35, self.docks[barrier - 1])

    def opening_near(self, here: tuple[float, float]) -> int | None:
        """The barrier whose opening ``here`` is close to (in it, or about to go in)."""
        for k, (x, y) in enumerate(zip(self.barriers, self.openings, strict=True), 1):
            if abs(here[0] - x) < 1.4 and abs(here[1] - y) < 1.0:
                return k
        return None

    def siding(self, barrier: int, here: tuple[float, float]) -> tuple[float, float]:
        """Where a robot that gives way at ``barrier``'s opening waits, on its own side,
        clear of the way in and out of the opening."""
        x, y = self.barriers[barrier - 1], self.openings[barrier - 1]
        side = 1.0 if here[0] > x else -1.0
        return (x + side * 1.3, y - 0.45)

    def route(
        self, here: tuple[float, float], to: tuple[float, float]
    ) -> list[tuple[float, float]]:
        """Waypoints from here to ``to`` through the openings of the barriers between."""
        a, b = self.bay_of(here[0]), self.bay_of(to[0])
        points: list[tuple[float, float]] = []
        step = 1 if b > a else -1
        for bay in range(a, b, step):
            k = bay if step > 0 else bay - 1  # the barrier crossed
            x, y = self.barriers[k - 1], self.openings[k - 1]
            points += [(x - GATE * step, y), (x + GATE * step, y)]
        return [*points, to]


class Relay(Blackboard):
    """What a robot knows of the relay: who announced which bay when, and the latest
    D, G and R heard at each dock (teammates' messages only)."""

    Args = LayoutArgs

    def __init__(self) -> None:
        self.layout = Layout(LayoutArgs())
        self.started = 0.0
        self.announced: dict[int, tuple[float, str]] = {}
        """Bay → (sim time, robot) of the latest A heard."""
        self.offers: dict[int, tuple[float, str, str, str]] = {}
        """Dock → (sim time, robot, height, baton) of the latest D heard."""
        self.grabs: dict[int, tuple[float, str]] = {}
        self.releases: dict[int, tuple[float, str]] = {}
        self.binned: list[tuple[float, str, str]] = []

    def start(self, ctx: Context[Relay]) -> None:
        self.layout = Layout(ctx.args)
        self.started = ctx.now

    def update(self, ctx: Context[Relay]) -> None:
        for t, robot, kind, data in ctx.events:
            if kind == "A":
                bay = int(data.get("bay", 0))
                if t > self.announced.get(bay, (-math.inf, ""))[0]:
                    self.announced[bay] = (t, robot)
            elif kind in ("D", "G", "R"):
                dock = int(data.get("dock", 0))
                if kind == "D":
                    if t > self.offers.get(dock, (-math.inf,))[0]:
                        height, baton = str(data.get("height", "")), str(data.get("baton", ""))
                        self.offers[dock] = (t, robot, height, baton)
                else:
                    table = self.grabs if kind == "G" else self.releases
                    if t > table.get(dock, (-math.inf, ""))[0]:
                        table[dock] = (t, robot)

    def heard_within(self, bay: int, now: float, window: float) -> bool:
        """Whether a teammate announced ``bay`` in the last ``window`` sim seconds."""
        last = self.announced.get(bay)
        return last is not None and now - last[0] < window

    def silent_for(self, bay: int, now: float) -> float:
        """Sim seconds since a teammate last announced ``bay`` (since the start if none)."""
        return now - self.announced.get(bay, (self.started, ""))[0]

    def live_offer(self, dock: int, now: float) -> tuple[float, str, str, str] | None:
        """The offer at ``dock`` if one is out and not yet taken."""
        offer = self.offers.get(dock)
        if offer is None or now - offer[0] > OFFER_FRESH:
            return None
        grab = self.grabs.get(dock)
        if grab is not None and grab[0] >= offer[0] and grab[1] != offer[1]:
            # taken: a fresh D after the G would be a new offer
            return None
        return offer


class RelayBayArgs(msgspec.Struct, kw_only=True, frozen=True):
    """The arguments of ``relay-bay`` (the type's ``defaults.args`` < the robot's
    ``robot_args`` < the set's own ``args``). Times are sim seconds."""

    bay: int = 1
    """The bay this set operates (1: the start's)."""
    speed: float = 0.4
    """Travel speed (m/s)."""
    announce: float = 2.0
    """How often the robot operating the bay repeats its A."""
    recent: float = 6.0
    """An A older than this does not count (no taker: go round)."""
    offer_every: float = 1.5
    """How often a giver repeats its D until it hears G."""
    grasp_timeout: float = 30.0
    """A giver with no G by then carries the baton round itself."""
    release_timeout: float = 10.0
    """A taker with no R by then backs off anyway."""
    spare_after: float = 30.0
    """How long a bay must have gone unannounced before a spare takes it up."""
    near: float = 0.15
    """Not read by this set, nor by anything: meant for avoid-obstacles (its IR distance,
    m), but the agent starts competences with no arguments, so avoid-obstacles keeps its
    own 0.15 whatever a mission file says. Taken here so that a mission file giving it (the
    shipped one does) is not refused as misspelled."""


@behavior("relay-bay")
class RelayBay(BehaviorSet):
    """Operate in one bay of the relay (see the module's docstring)."""

    Args = RelayBayArgs
    args: RelayBayArgs
    blackboard = Relay

    def __init__(self, name: str, task: str, args: RelayBayArgs | Mapping[str, Any]) -> None:
        """``args``: a :class:`RelayBayArgs` (a plain dict is read as one, its missing keys
        at their defaults)."""
        typed: RelayBayArgs = typed_args(RelayBayArgs, args) if isinstance(args, Mapping) else args
        super().__init__(name, task, typed)
        self.bay = typed.bay
        self.speed = typed.speed
        self.announce = typed.announce
        self.recent = typed.recent
        self.offer_every = typed.offer_every
        self.grasp_timeout = typed.grasp_timeout
        self.release_timeout = typed.release_timeout
        self.spare_after = typed.spare_after
        self.nav = Navigator(detour=1.5, close=0.6, blocked=0.15)
        """(A Nomad's ring IRs read from its skin: 15 cm is close.)"""
        self.phase = "decide"
        self.since = 0.0
        self.path: list[tuple[float, float]] = []
        self.then = "decide"
        self.face: float | None = None
        self.last_announce = -math.inf
        self.last_said = -math.inf
        self.height = "low"
        """Where this robot holds its baton: the human hands it low; a taker grasps at the
        height the giver's D named."""
        self.passed = False
        self.tries = 0
        self.dock = 0
        self.offer_at = -math.inf
        self.failed: tuple[int, str] | None = None
        """(barrier, baton) of a hand-over that failed: that baton goes round instead."""
        self.crossing: tuple[int, str] | None = None
        self.let_go = -math.inf
        """The sim time of the last offer this robot gave up taking (it missed it)."""
        self.backed_from = (0.0, 0.0)
        self.resume: tuple[tuple[float, float], str, float | None] = ((0.0, 0.0), "decide", None)
        self.active = False
        self.suppresses = ()

    # -- ALLIANCE's inputs -------------------------------------------------------------

    def applicable(self, ctx: Context[Relay]) -> bool:
        if self.active:
            return True  # two robots on one bay: ALLIANCE's acquiescence settles it
        board = ctx.board
        pose = pose_of(ctx)
        if pose is None:
            return False
        here = board.layout.bay_of(pose[0])
        if here == self.bay:
            return not board.heard_within(self.bay, ctx.now, self.recent)
        if board.silent_for(self.bay, ctx.now) < self.spare_after:
            return False
        if not board.heard_within(here, ctx.now, self.recent):
            return False  # the bay it stands in wants it first
        vacant = [
            b
            for b in range(1, board.layout.bays + 1)
            if b != here and board.silent_for(b, ctx.now) >= self.spare_after
        ]
        return min(vacant, key=lambda b: (abs(b - here), b)) == self.bay

    def activate(self, ctx: Context[Relay]) -> None:
        self.active = True
        self.phase, self.since = "decide", ctx.now
        self.last_announce = -math.inf
        self.nav.headway.clear()

    def deactivate(self, ctx: Context[Relay], reason: str) -> None:
        self.active = False
        self.path = []

    # -- the relay -----------------------------------------------------------------------

    def step(self, ctx: Context[Relay]) -> Step:
        board = ctx.board
        if ctx.now - self.last_announce >= self.announce:
            ctx.emit("A", {"bay": self.bay})
            self.last_announce = ctx.now
        self.suppresses = ()
        pose = pose_of(ctx)
        if pose is None:
            return Step.running(Command.stop())
        handler = getattr(self, f"_{self.phase}")
        out: Step | Command = handler(ctx, board, pose)
        return out if isinstance(out, Step) else Step.running(out)

    def _to(self, ctx: Context[Relay], phase: str) -> None:
        self.phase, self.since = phase, ctx.now
        if phase == "offer":
            self.offer_at = ctx.now

    def _go(
        self,
        ctx: Context[Relay],
        here: tuple[float, float],
        to: tuple[float, float],
        then: str,
        face: float | None = None,
    ) -> None:
        """Set off along the route to ``to``, then turn to ``face`` and go on with ``then``."""
        self.path = ctx.board.layout.route(here, to)
        self.then, self.face = then, face
        self._to(ctx, "travel")

    def _holding(self, ctx: Context[Relay]) -> bool:
        return ctx.frame.gripper == "closed" and bool(ctx.frame.beam)

    def _baton(self, ctx: Context[Relay]) -> str:
        return str(ctx.frame.extra.get("held", ""))

    def _grip(self, ctx: Context[Relay]) -> str:
        return "close" if ctx.frame.gripper == "closed" else "hold"

    def _decide(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Step | Command:
        lay = board.layout
        here = (pose[0], pose[1])
        bay = lay.bay_of(pose[0])
        half = ctx.body.length / 2
        if self._holding(ctx):
            if bay == lay.bays:
                drop = (lay.bin[0] - half - 0.1, lay.bin[1])
                self._go(ctx, here, drop, "drop", face=0.0)
                return Command(gripper="close")
            baton = self._baton(ctx)
            taker_there = board.silent_for(bay + 1, ctx.now) < self.recent
            if taker_there and self.failed != (bay, baton):
                self._go(ctx, here, lay.give_pose(bay, half), "offer", face=0.0)
            else:
                x, y = lay.barriers[bay - 1], lay.openings[bay - 1]
                self.crossing = (bay, baton)
                self._go(ctx, here, (x + GATE, y), "crossed")
            return Command(gripper="close")
        if ctx.frame.gripper == "closed":
            return Command(gripper="open")  # nothing (or no longer anything) in it
        if bay != self.bay:
            home = lay.start if self.bay == 1 else lay.take_pose(self.bay - 1, half)
            self._go(ctx, here, home, "decide")
            return Command.stop()
        if self.passed:
            self.passed = False
            return Step.done(Command.stop())
        if self.bay == 1:
            self._go(ctx, here, lay.start, "ask", face=0.0)
        else:
            self._go(ctx, here, lay.take_pose(self.bay - 1, half), "wait_offer", face=math.pi)
        return Command.stop()

    def _travel(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Command:
        here = (pose[0], pose[1])
        grip = self._grip(ctx)
        while self.path:
            last = len(self.path) == 1
            if math.dist(here, self.path[0]) > (ARRIVED if last else PASSED):
                break
            self.path.pop(0)
        if self.path and self._give_way(ctx, board, here):
            return Command(gripper=grip)
        if self.path:
            slow = 0.5 if len(self.path) == 1 and math.dist(here, self.path[0]) < 0.5 else 1.0
            c = self.nav.go(ctx, self.path[0], self.speed * slow)
            return Command(c.left, c.right, grip)
        if self.face is not None:
            c, there = turn_to(ctx, self.face)
            if not there:
                return Command(c.left, c.right, grip)
        self._to(ctx, self.then)
        return Command(gripper=grip)

    def _give_way(self, ctx: Context[Relay], board: Relay, here: tuple[float, float]) -> bool:
        """The traffic rule at the openings, one robot wide: a robot on its way toward the
        start gives way to one on its way toward the bin. Blocked near an opening, it goes
        aside and waits ``YIELD`` s, then takes its route again."""
        if self.then == "aside" or self.path[0][0] >= here[0] - 0.2:
            return False  # going aside already, or heading toward the bin: right of way
        pose = pose_of(ctx)
        if pose is None:
            return False
        to = self.path[0]
        off = abs(wrap(math.atan2(to[1] - here[1], to[0] - here[0]) - pose[2]))
        if off > 0.5 or _unmapped_ahead(ctx, board.layout) > 0.45:
            return False  # not yet on its way, or nothing but walls in the way
        barrier = board.layout.opening_near(here)
        if barrier is None:
            return False
        self.resume = (self.path[-1], self.then, self.face)
        self.path = [board.layout.siding(barrier, here)]
        self.then, self.face = "aside", None
        return True

    def _aside(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Command:
        if ctx.now - self.since < YIELD:
            return Command(gripper=self._grip(ctx))
        to, then, face = self.resume
        self._go(ctx, (pose[0], pose[1]), to, then, face)
        return Command(gripper=self._grip(ctx))

    def _crossed(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Command:
        if self.crossing is not None:
            barrier, baton = self.crossing
            ctx.emit("around", {"barrier": barrier, "baton": baton})
            self.crossing = None
        self._to(ctx, "decide")
        return Command(gripper=self._grip(ctx))

    # first bay: the human at the start

    def _ask(self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]) -> Command:
        if ctx.frame.beam:
            if ctx.frame.gripper == "closed":
                self.height = "low"
                self._to(ctx, "decide")
            return Command(gripper="close")
        if ctx.frame.gripper == "closed":
            return Command(gripper="open")
        if math.dist((pose[0], pose[1]), board.layout.start) > 0.3:
            self._to(ctx, "decide")  # shoved off the start
            return Command.stop()
        if ctx.now - self.last_said >= ASK_EVERY:
            ctx.emit("ask", {"bay": self.bay})
            self.last_said = ctx.now
        return Command.stop()

    # taking a baton at the previous barrier's dock

    def _wait_offer(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Command:
        if self._holding(ctx):
            self._to(ctx, "decide")
            return Command(gripper="close")
        dock = self.bay - 1
        offer = board.live_offer(dock, ctx.now)
        if offer is not None and offer[0] > self.let_go:
            self.dock, self.tries = dock, 0
            self._to(ctx, "take")
        return Command(gripper="open")

    def _take(self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]) -> Command:
        lay = board.layout
        self.suppresses = ("avoid-obstacles",)
        if ctx.frame.beam:
            ctx.emit("G", {"dock": self.dock})
            offer = board.offers.get(self.dock)
            self.height = offer[2] if offer else "high"
            self.last_said = ctx.now
            self._to(ctx, "wait_release")
            return Command(gripper="close")
        offer = board.live_offer(self.dock, ctx.now)
        if offer is None:  # the giver stopped offering (it went round, or died)
            self._back(ctx, "decide")
            return Command(gripper="open")
        x = lay.barriers[self.dock - 1] + lay.fence / 2 + ctx.body.length / 2
        target = (x - 0.3, lay.docks[self.dock - 1] + OFFSETS[self.tries % len(OFFSETS)])
        blocked = ctx.ahead("left") < 0.03 or ctx.ahead("right") < 0.03
        if pose[0] < x + 0.03 or blocked or (ctx.frame.bump and ctx.frame.bump[0]):
            self.tries += 1  # at the fence and no baton between the fingers: missed
            if self.tries >= TRIES:
                self.let_go = offer[0]  # let this offer go
                self._back(ctx, "decide")
            else:
                self._back(ctx, "take")
            return Command(gripper="open")
        return self._drive(ctx, target, 0.08, "open")

    def _wait_release(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Command:
        self.suppresses = ("avoid-obstacles",)
        rel = board.releases.get(self.dock)
        if rel is not None and rel[0] >= self.since - 0.5:
            self._back(ctx, "decide")
        elif ctx.now - self.since >= self.release_timeout:
            self._back(ctx, "decide")  # no word from the giver: try to leave with it
        elif ctx.now - self.last_said >= 2.0:
            ctx.emit("G", {"dock": self.dock})
            self.last_said = ctx.now
        return Command(gripper="close")

    # giving a baton at the barrier ahead

    def _offer(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Command:
        lay = board.layout
        barrier = lay.bay_of(pose[0])
        self.suppresses = ("avoid-obstacles",)
        if not self._holding(ctx):
            self._to(ctx, "decide")
            return Command(gripper=self._grip(ctx))
        x = lay.barriers[barrier - 1] - lay.fence / 2 - ctx.body.length / 2
        grab = board.grabs.get(barrier)
        if grab is not None and grab[0] >= self.offer_at and grab[1] != ctx.robot:
            ctx.emit("R", {"dock": barrier, "baton": self._baton(ctx)})
            self.passed = True
            self._back(ctx, "decide")
            return Command(gripper="open")
        waited = ctx.now - self.offer_at
        taker_gone = board.silent_for(barrier + 1, ctx.now) >= self.recent
        if waited >= self.grasp_timeout or (taker_gone and waited >= self.recent):
            self.failed = (barrier, self._baton(ctx))
            self._back(ctx, "decide")
            return Command(gripper="close")
        if pose[0] < x - 0.06 and ctx.ahead("left") > 0.05 and ctx.ahead("right") > 0.05:
            return self._drive(ctx, (x + 0.5, lay.docks[barrier - 1]), 0.1, "close")
        if ctx.now - self.last_said >= self.offer_every:
            other = "high" if self.height == "low" else "low"
            ctx.emit("D", {"dock": barrier, "height": other, "baton": self._baton(ctx)})
            self.last_said = ctx.now
        return Command(gripper="close")

    def _drop(self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]) -> Command:
        if ctx.frame.gripper == "closed":
            if not self.passed:
                ctx.emit("binned", {"baton": self._baton(ctx)})
                self.passed = True
            return Command(gripper="open")
        self._back(ctx, "decide")
        return Command(gripper="open")

    # backing away from a dock, the bin or the start

    def _back(self, ctx: Context[Relay], then: str) -> None:
        self.then = then
        pose = pose_of(ctx)
        self.backed_from = (pose[0], pose[1]) if pose else (0.0, 0.0)
        self._to(ctx, "backing")

    def _backing(
        self, ctx: Context[Relay], board: Relay, pose: tuple[float, float, float]
    ) -> Command:
        """Back away 30 cm. One that cannot get away holding a baton (the giver on the other
        side still holds it: it died so) lets go after ``STUCK_AFTER``."""
        self.suppresses = ("avoid-obstacles",)
        grip = self._grip(ctx)
        moved = math.dist(self.backed_from, (pose[0], pose[1]))
        waited = ctx.now - self.since
        if moved >= 0.3 or (waited >= 3.0 and grip != "close"):
            self._to(ctx, self.then)
            return Command(gripper=grip)
        if waited >= STUCK_AFTER:
            self._to(ctx, self.then)
            return Command(gripper="open")  # held fast from the other side: let go
        return Command(-0.2, -0.2, grip)

    def _drive(
        self, ctx: Context[Relay], target: tuple[float, float], v: float, grip: str
    ) -> Command:
        c = steer(ctx, target, v)
        return Command(c.left, c.right, grip)
