"""What every figure of one run's report shares: the colour and the name of each behavior
set, one time axis, the faults (numbered, each in words), the zones' look.

A figure that draws something for a behavior set tags the artist with the set
(:func:`tag`: its ``gid`` is ``set:<name>``), so that :func:`colours_in` can read back,
from the figure itself, the colour each set was drawn in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from matplotlib.colors import to_hex, to_rgba
from matplotlib.figure import Figure

from alliance_app.colours import IDLE_COLOUR, UNKNOWN_COLOUR, named_colour
from alliance_app.scene import Scene

FAULT_COLOUR = "#222222"
"""Fault lines and their numbers (no behavior set is drawn in near-black)."""
ABSENT_COLOUR = "#ececec"
"""Behind the time a robot's agent was not running (before it joined, after it died)."""
OBJECT_FILL, OBJECT_EDGE = "#c8a165", "#6b4f23"
"""Movable objects."""
FIXED_FILL = "#777777"

ZONES: dict[str, tuple[str | None, str]] = {
    "goal": ("#d8edd0", "#3f7f30"),
    "start": ("#e1e8f4", "#5b6f96"),
    "entrance": ("#ebebeb", "#707070"),
}
"""The (fill, edge) of the zone kinds every kind of mission has."""
OTHER_ZONES: tuple[tuple[str, str], ...] = (
    ("#f8ecc0", "#9c7a12"),
    ("#f4dde8", "#9a4f72"),
    ("#dff0f0", "#3f8282"),
    ("#ece3f6", "#6e5596"),
)
"""The (fill, edge) of a mission's own zone kinds, in the order of their names."""
OUTLINE, LARGE = "#8a8a8a", 0.2
"""A zone over more than ``LARGE`` of the room is drawn as an outline only (a part of the
room that holds the other zones), in ``OUTLINE``."""


def zone_style(zone: dict[str, Any], layout: dict[str, Any]) -> tuple[str | None, str]:
    """A zone's (fill, edge): by its kind, or as an outline when it is large; a kind of a
    mission's own gets a colour of :data:`OTHER_ZONES` (the same for each zone of it)."""
    arena = layout.get("arena") or {}
    room = float(arena.get("width", 0.0)) * float(arena.get("height", 0.0))
    w, h = zone["size"]
    if room > 0 and w * h > LARGE * room:
        return None, OUTLINE
    kind = str(zone["kind"])
    if kind in ZONES:
        return ZONES[kind]
    others = sorted({str(z["kind"]) for z in layout.get("zones", [])} - set(ZONES))
    i = others.index(kind) if kind in others else 0
    return OTHER_ZONES[i % len(OTHER_ZONES)]


def tag(artist: Any, behavior_set: str) -> Any:
    """Mark an artist as drawn for a behavior set (read back by :func:`colours_in`)."""
    artist.set_gid(f"set:{behavior_set}")
    return artist


def colours_in(fig: Figure) -> dict[str, set[str]]:
    """Each behavior set's colours in a figure, from the artists tagged with it (RGB only:
    a shaded span is the set's colour, lighter by its alpha)."""
    out: dict[str, set[str]] = {}
    for artist in fig.findobj():
        gid = artist.get_gid()
        if not isinstance(gid, str) or not gid.startswith("set:"):
            continue
        found = out.setdefault(gid.removeprefix("set:"), set())
        colours: list[Any] = []
        if hasattr(artist, "get_facecolor") and not hasattr(artist, "get_xydata"):
            fc = artist.get_facecolor()
            colours += list(fc) if _is_array(fc) else [fc]
        if hasattr(artist, "get_color") and hasattr(artist, "get_xydata"):  # a Line2D
            colours.append(artist.get_color())
        if hasattr(artist, "get_colors"):  # a LineCollection
            colours += list(artist.get_colors())
        found.update(to_hex(c, keep_alpha=False) for c in colours if _visible(c))
    return out


def _is_array(c: Any) -> bool:
    return hasattr(c, "ndim") and c.ndim == 2


def _visible(c: Any) -> bool:
    if isinstance(c, str) and c == "none":
        return False
    return float(to_rgba(c)[3]) > 0


@dataclass
class Style:
    """One run's look: set colours, the figures' names of sets, the time axis, faults."""

    colours: Mapping[str, str]
    """Behavior set → colour (:attr:`Scene.set_colours`)."""
    labels: Mapping[str, str] = field(default_factory=dict)
    """Behavior set → its abbreviation (the mission package's ``labels``)."""
    end: float = 0.0
    """The run's last sim time: every time axis runs from 0 to it."""
    faults: Sequence[Mapping[str, Any]] = ()

    @classmethod
    def of(
        cls,
        scene: Scene,
        labels: Mapping[str, str] | None = None,
        end: float | None = None,
        faults: Sequence[Mapping[str, Any]] | None = None,
    ) -> Style:
        faults = list(scene.faults if faults is None else faults)
        last = max([scene.end, *(float(f.get("sim_time", 0.0)) for f in faults)])
        return cls(scene.set_colours, dict(labels or {}), end if end else last, faults)

    def colour(self, behavior_set: str | None) -> str:
        if behavior_set is None:
            return IDLE_COLOUR
        return self.colours.get(behavior_set, UNKNOWN_COLOUR)

    def short(self, behavior_set: str) -> str:
        """The name a figure with little room gives a set (its abbreviation)."""
        return self.labels.get(behavior_set, behavior_set)

    def long(self, behavior_set: str) -> str:
        """A set's name in a key: its abbreviation and what it stands for."""
        short = self.labels.get(behavior_set)
        return f"{short} = {behavior_set}" if short and short != behavior_set else behavior_set

    @property
    def abbreviates(self) -> bool:
        return any(k != v for k, v in self.labels.items())

    def fault_words(self, f: Mapping[str, Any]) -> str:
        return describe_fault(f, self.faults)


def label_colour(robot: str) -> str:
    """The colour of a robot's name tag: the colour it is named after, else black."""
    return named_colour(robot) or "#111111"


def _percent(p: Any) -> str:
    return f"{100 * float(p):.0f} %"


def describe_fault(f: Mapping[str, Any], faults: Sequence[Mapping[str, Any]] = ()) -> str:
    """A fault of the controller's log in a few words: ``seize scout``, ``partition
    a | b``, ``heal: partition a | b``."""
    kind = str(f.get("kind", ""))
    robot = str(f.get("robot") or "")
    said = f"{kind} {robot}".strip()
    if kind == "transport":
        said = _transport_words(f.get("directive") or {})
    elif kind == "heal":
        ids = list(f.get("heals") or [])
        healed = [g for g in faults if g.get("id") in ids and g.get("kind") != "heal"]
        what = [describe_fault(g, ()) for g in healed] or ids
        said = (
            f"heal: {'; '.join(what)} {'end' if len(what) > 1 else 'ends'}"
            if what
            else "heal: every fault ends"
        )
    elif kind == "world":
        said = _world_words(f.get("world") or {}, robot)
    elif kind == "replace":
        said = f"replace {robot} by {f.get('by', '?')}"
    effect = str(f.get("effect") or "")
    if effect.startswith("none"):
        said += " (no effect)"
    return said


def _transport_words(d: Mapping[str, Any]) -> str:
    k = str(d.get("kind", "transport"))
    if k == "partition":
        groups = " | ".join(", ".join(g) for g in d.get("groups") or [])
        said = f"partition {groups}" if groups else "partition"
    elif k == "drop":
        said = f"drop {_percent(d.get('probability', 0))} of messages"
    elif k == "delay":
        jitter = float(d.get("jitter", 0.0))
        said = f"delay messages {float(d.get('delay', 0.0)):.2g} s" + (
            f" ± {jitter:.2g} s" if jitter else ""
        )
    elif k == "duplicate":
        said = f"duplicate {_percent(d.get('probability', 0))} of messages"
    elif k == "reorder":
        said = f"reorder {_percent(d.get('probability', 0))} of messages"
    else:
        said = k
    keys = str((d.get("scope") or {}).get("keys", "**"))
    return said if keys in ("**", "") else f"{said} on {keys}"


def _world_words(w: Mapping[str, Any], robot: str) -> str:
    k = str(w.get("kind", "world"))
    who = str(w.get("robot") or robot)
    sensor = str(w.get("sensor", ""))
    amount = float(w.get("amount", 0.0) or 0.0)
    return {
        "sensor_off": f"{who}'s {sensor} off",
        "sensor_noise": f"noise on {who}'s {sensor} ({amount:g})",
        "weaken": f"{who} weakened to {_percent(amount)}",
        "hold": f"{who} held in place",
        "remove_body": f"{who}'s body removed",
        "add_body": f"{who}'s body added",
        "add_object": f"object {w.get('object', '')} added",
        "remove_object": f"object {w.get('object', '')} removed",
    }.get(k, f"{k} {who}".strip())


ARRIVING = ("add", "replace", "restart")
"""Process faults after which a robot's body is in the world (the new one, for replace)."""


def arriving_robot(f: Mapping[str, Any]) -> str | None:
    """The robot whose body a fault brings into the world, if it brings one."""
    kind = f.get("kind")
    if kind == "replace":
        return str(f.get("by") or "") or None
    if kind in ARRIVING:
        return str(f.get("robot") or "") or None
    w = f.get("world") or {}
    if kind == "world" and w.get("kind") == "add_body":
        return str(w.get("robot") or f.get("robot") or "") or None
    return None
