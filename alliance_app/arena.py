"""Top-down pictures of a run: snapshots at the moments that matter, and an animation.

:func:`snapshots` draws one panel per moment (the start, the faults, the takeovers, the
end; at most :data:`MAX_PANELS`, spread over the run when there are more): walls, zones
(by kind, each labelled), objects, each robot with its heading and its name, and each
robot's trail since the start in the colour of the behavior set it had active there (the
colours of every figure of the report: :class:`~alliance_app.report_style.Style`).
:func:`animation` writes ``arena.gif`` of the whole run with Pillow, at most
:data:`MAX_FRAMES` frames, with the same colours, names, zone labels and a key.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.patheffects as pe
import matplotlib.pyplot as plt
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle
from PIL import Image, ImageDraw, ImageFont

from alliance_app.colours import IDLE_COLOUR, named_colour
from alliance_app.report_style import (
    FAULT_COLOUR,
    FIXED_FILL,
    OBJECT_EDGE,
    OBJECT_FILL,
    Style,
    arriving_robot,
    label_colour,
    tag,
    zone_style,
)
from alliance_app.scene import Scene, corners, layout

MAX_PANELS = 12
MAX_FRAMES = 150
PANEL_WIDTH = 4.6
"""Inches of one snapshot panel."""
HALO = [pe.withStroke(linewidth=2.6, foreground="white")]


def pick_moments(
    scene: Scene, most: int = MAX_PANELS, describe: Callable[[dict[str, Any]], str] | None = None
) -> list[tuple[float, str]]:
    """The start, the end, and up to ``most - 2`` of the moments between, evenly chosen."""
    moments = scene.moments(describe)
    if len(moments) <= most:
        return moments
    inner = moments[1:-1]
    step = len(inner) / (most - 2)
    chosen = [inner[int(i * step)] for i in range(most - 2)]
    return [moments[0], *chosen, moments[-1]]


def frame_for(scene: Scene, t: float, arriving: str | None = None) -> int:
    """The snapshot a panel of the moment ``t`` shows: the last one at or before it, or,
    for a fault that brings a robot in, the first one after it that holds that robot
    (within 5 s)."""
    i = scene.frame_index(t)
    if arriving is None:
        return i
    for j in range(i, len(scene.frames)):
        if scene.times[j] > t + 5.0:
            break
        if scene.times[j] >= t and arriving in scene.frames[j]:
            return j
    return i


def _trail(scene: Scene, robot: str, upto: int) -> list[tuple[float, float, str | None]]:
    """(x, y, active set) of a robot at every snapshot up to index ``upto``."""
    out = []
    for t, frame in zip(scene.times[: upto + 1], scene.frames[: upto + 1], strict=False):
        b = frame.get(robot)
        if b is None:
            continue
        out.append((b.x, b.y, scene.active_at(robot, t)))
    return out


def _zones(ax: Any, lay: dict[str, Any]) -> None:
    """Zones, the largest first (a small one over a large one), each labelled at its top left."""
    for z in sorted(lay["zones"], key=lambda z: -z["size"][0] * z["size"][1]):
        (cx, cy), (w, h) = z["center"], z["size"]
        fill, edge = zone_style(z, lay)
        ax.add_patch(
            Rectangle(
                (cx - w / 2, cy - h / 2),
                w,
                h,
                facecolor=fill or "none",
                edgecolor=edge,
                lw=0.8,
                ls="-" if fill else (0, (4, 3)),
                zorder=0.5,
            )
        )
        ax.text(
            cx - w / 2 + 0.05,
            cy + h / 2 - 0.05,
            z["name"],
            fontsize=7,
            color=edge,
            ha="left",
            va="top",
            zorder=0.6,
            path_effects=HALO,
        )


def _draw_panel(
    ax: Any,
    scene: Scene,
    style: Style,
    i: int,
    title: str,
    focus: str | None = None,
    at: float | None = None,
) -> None:
    """One panel: snapshot ``i``, titled with the moment ``at`` (the snapshot's own time
    too, when it is more than half a second away)."""
    lay = layout(scene.world)
    arena = lay["arena"]
    if arena:
        ax.add_patch(
            Rectangle((0, 0), arena["width"], arena["height"], fill=False, lw=1.5, color="k")
        )
    _zones(ax, lay)
    for wall in lay["walls"]:
        (x0, y0), (x1, y1) = wall["from"], wall["to"]
        ax.plot([x0, x1], [y0, y1], color="k", lw=2)
    for fixed in lay["fixed"]:
        ax.add_patch(Polygon(fixed["corners"], closed=True, color=FIXED_FILL, lw=0))
    t = scene.times[i] if scene.times else 0.0
    frame = scene.frames[i] if scene.frames else {}
    for body in frame.values():
        length, width = scene.size_of(body)
        pts = corners(body.x, body.y, body.heading, length, width)
        if not scene.is_robot(body):
            ax.add_patch(Polygon(pts, closed=True, fc=OBJECT_FILL, ec=OBJECT_EDGE, lw=0.8))
            continue
        _trails(ax, scene, style, body.id, i)
        active = scene.active_at(body.id, t)
        named = named_colour(body.id)
        patch = Polygon(
            pts,
            closed=True,
            fc=style.colour(active),
            ec=named or "k",
            lw=1.6 if named else 0.6,
            zorder=3,
        )
        ax.add_patch(tag(patch, active) if active else patch)
        nose = (
            body.x + math.cos(body.heading) * length * 0.7,
            body.y + math.sin(body.heading) * length * 0.7,
        )
        ax.plot([body.x, nose[0]], [body.y, nose[1]], color="k", lw=1, zorder=3.1)
        ax.text(
            body.x,
            body.y - max(length, width) * 0.6,
            body.id,
            fontsize=8,
            fontweight="bold",
            color=label_colour(body.id),
            ha="center",
            va="top",
            zorder=4,
            path_effects=HALO,
        )
        if body.id == focus:
            ax.add_patch(
                Circle(
                    (body.x, body.y),
                    max(length, width) * 0.9,
                    fill=False,
                    ec=FAULT_COLOUR,
                    lw=1.2,
                    ls=(0, (2, 2)),
                    zorder=3.5,
                )
            )
    when = t if at is None else at
    shown = f" (snapshot at {t:.1f} s)" if abs(t - when) > 0.5 else ""
    ax.set_title(f"{when:.1f} s: {title}{shown}", fontsize=9)
    ax.set_aspect("equal")
    if arena:
        ax.set_xlim(-0.1, arena["width"] + 0.1)
        ax.set_ylim(-0.1, arena["height"] + 0.1)
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def _trails(ax: Any, scene: Scene, style: Style, robot: str, upto: int) -> None:
    """A robot's trail, one collection of segments per behavior set (tagged with it)."""
    trail = _trail(scene, robot, upto)
    by_set: dict[str | None, list[list[tuple[float, float]]]] = {}
    for (xa, ya, _), (xb, yb, active) in itertools.pairwise(trail):
        by_set.setdefault(active, []).append([(xa, ya), (xb, yb)])
    for active, segments in by_set.items():
        lines = LineCollection(
            segments, colors=style.colour(active), linewidths=1.6, capstyle="round", zorder=2
        )
        ax.add_collection(tag(lines, active) if active else lines)


def _focus(style: Style, t: float, label: str) -> tuple[str | None, str | None]:
    """(robot to ring, robot arriving) of the fault a panel shows, if it shows one."""
    for f in style.faults:
        if abs(float(f.get("sim_time", -1e9)) - t) < 1e-9 and style.fault_words(f) == label:
            robot = str(f.get("robot") or "") or None
            arriving = arriving_robot(f)
            return arriving or robot, arriving
    return None, None


def snapshots(scene: Scene, style: Style | None = None) -> Figure | None:
    """The snapshot panels as one figure; None for a record with no snapshots. Each set's
    artists are tagged with it (:func:`~alliance_app.report_style.colours_in`)."""
    if not scene.frames:
        return None
    style = style or Style.of(scene)
    moments = pick_moments(scene, describe=style.fault_words)
    cols = 2 if len(moments) in (2, 4) else min(3, len(moments))
    rows = math.ceil(len(moments) / cols)
    lay = layout(scene.world)
    aspect = 1.0
    if lay["arena"]:
        aspect = lay["arena"]["height"] / lay["arena"]["width"]
    sets = sorted({s for r in scene.sets.values() for s, _task in r})
    fig, axes = plt.subplots(
        rows,
        cols,
        figsize=(PANEL_WIDTH * cols, rows * (PANEL_WIDTH * aspect + 0.45) + 0.5 + 0.1 * len(sets)),
        squeeze=False,
        layout="constrained",
    )
    for ax, (t, label) in zip(axes.flat, moments, strict=False):
        ring, arriving = _focus(style, t, label)
        _draw_panel(ax, scene, style, frame_for(scene, t, arriving), label, ring, t)
    for ax in list(axes.flat)[len(moments) :]:
        ax.axis("off")
    handles = [
        tag(Rectangle((0, 0), 1, 1, color=style.colour(s), label=style.long(s)), s) for s in sets
    ] + [Rectangle((0, 0), 1, 1, color=IDLE_COLOUR, label="no set active")]
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=len(handles) if len(handles) <= 2 * cols else math.ceil(len(handles) / 2),
        fontsize=8,
        title="trails and bodies: the behavior set active there",
        title_fontsize=8,
    )
    fig.suptitle("the arena at the moments that matter")
    return fig


# -- the animation ------------------------------------------------------------------------


def _font(size: int) -> Any:
    path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
    try:
        return ImageFont.truetype(str(path), size)
    except OSError:
        return ImageFont.load_default(size)


def _rgb(colour: str) -> tuple[int, int, int]:
    h = colour.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def _key_rows(
    entries: list[tuple[str, str]], font: Any, width: int, pad: int
) -> list[list[tuple[str, str, int]]]:
    """The key's entries (colour, text) laid out in rows that fit ``width``: each with its
    x."""
    rows: list[list[tuple[str, str, int]]] = [[]]
    x = pad
    for colour, text in entries:
        w = 18 + int(font.getlength(text)) + 16
        if rows[-1] and x + w > width - pad:
            rows.append([])
            x = pad
        rows[-1].append((colour, text, x))
        x += w
    return rows


def animation(
    scene: Scene, out: Path, style: Style | None = None, width_px: int = 800
) -> dict[str, str] | None:
    """Write an animated GIF of the whole run into ``out``; the colour it drew each
    behavior set in, or None if there is nothing to draw."""
    if not scene.frames:
        return None
    style = style or Style.of(scene)
    lay = layout(scene.world)
    arena = lay["arena"] or {"width": 4.0, "height": 4.0}
    margin = 0.1
    scale = width_px / (arena["width"] + 2 * margin)
    map_h = round((arena["height"] + 2 * margin) * scale)
    small, text_font = _font(12), _font(13)
    sets = sorted({s for r in scene.sets.values() for s, _task in r})
    used: dict[str, str] = {}

    def colour(s: str | None) -> str:
        c = style.colour(s)
        if s is not None:
            used[s] = c
        return c

    entries = [(colour(s), style.long(s)) for s in sets] + [(IDLE_COLOUR, "no set active")]
    key = _key_rows(entries, small, width_px, 8)
    band = 28 + 20 * len(key) + 6
    height_px = map_h + band

    def px(x: float, y: float) -> tuple[float, float]:
        return (x + margin) * scale, map_h - (y + margin) * scale

    n = len(scene.frames)
    picks = sorted({round(i * (n - 1) / max(1, MAX_FRAMES - 1)) for i in range(min(n, MAX_FRAMES))})
    # the layout, the key and the trails so far, drawn once; each frame is a copy with the
    # bodies, the names and the caption
    canvas = Image.new("RGB", (width_px, height_px), "white")
    d = ImageDraw.Draw(canvas)
    x0, y0 = px(0, 0)
    x1, y1 = px(arena["width"], arena["height"])
    for z in sorted(lay["zones"], key=lambda z: -z["size"][0] * z["size"][1]):
        (cx, cy), (w, h) = z["center"], z["size"]
        fill, edge = zone_style(z, lay)
        rect = (*px(cx - w / 2, cy + h / 2), *px(cx + w / 2, cy - h / 2))
        d.rectangle(rect, fill=_rgb(fill) if fill else None, outline=_rgb(edge), width=1)
    for z in lay["zones"]:
        (cx, cy), (w, h) = z["center"], z["size"]
        _fill, edge = zone_style(z, lay)
        at = px(cx - w / 2, cy + h / 2)
        d.text((at[0] + 4, at[1] + 3), z["name"], fill=_rgb(edge), font=small)
    d.rectangle((x0, y1, x1, y0), outline="black", width=2)
    for wall in lay["walls"]:
        d.line((*px(*wall["from"]), *px(*wall["to"])), fill="black", width=3)
    for fixed in lay["fixed"]:
        d.polygon([px(*c) for c in fixed["corners"]], fill=_rgb(FIXED_FILL))
    for r, row in enumerate(key):
        y = map_h + 28 + 20 * r
        for c, text, x in row:
            d.rectangle((x, y + 2, x + 13, y + 15), fill=_rgb(c), outline="black")
            d.text((x + 18, y), text, fill="black", font=small)
    where: dict[str, tuple[float, float]] = {}
    images = []
    last = 0
    for i in picks:
        for j in range(last, i + 1):  # the trail runs over every snapshot, drawn or not
            t = scene.times[j]
            for gone in set(where) - set(scene.frames[j]):
                del where[gone]  # seized or removed: a trail starts afresh if it returns
            for b in scene.frames[j].values():
                if scene.is_robot(b):
                    p = px(b.x, b.y)
                    if b.id in where:
                        c = colour(scene.active_at(b.id, t))
                        d.line((*where[b.id], *p), fill=_rgb(c), width=2)
                    where[b.id] = p
        last = i + 1
        img = canvas.copy()
        draw = ImageDraw.Draw(img)
        t = scene.times[i]
        names: list[tuple[tuple[float, float], str]] = []
        for b in scene.frames[i].values():
            length, width = scene.size_of(b)
            pts = [px(*p) for p in corners(b.x, b.y, b.heading, length, width)]
            if not scene.is_robot(b):
                draw.polygon(pts, fill=_rgb(OBJECT_FILL), outline=_rgb(OBJECT_EDGE))
                continue
            named = named_colour(b.id)
            c = colour(scene.active_at(b.id, t))
            draw.polygon(pts, fill=_rgb(c), outline=_rgb(named) if named else "black", width=2)
            nose = px(
                b.x + math.cos(b.heading) * length * 0.7,
                b.y + math.sin(b.heading) * length * 0.7,
            )
            draw.line((*px(b.x, b.y), *nose), fill="black", width=2)
            names.append((px(b.x, b.y - max(length, width) * 0.6), b.id))
        for at, robot in names:  # over every body, so that no object hides a name
            draw.text(
                at,
                robot,
                fill=_rgb(label_colour(robot)),
                font=small,
                anchor="mt",
                stroke_width=2,
                stroke_fill="white",
            )
        recent = [f for f in style.faults if t - 5.0 <= float(f.get("sim_time", -1e9)) <= t]
        caption = f"sim time {t:6.1f} s"
        if recent:
            f = recent[-1]
            caption += f"    fault at {float(f['sim_time']):.1f} s: {style.fault_words(f)}"
        draw.text((8, map_h + 6), caption, fill="black", font=text_font)
        images.append(img.quantize(colors=96, method=Image.Quantize.FASTOCTREE))
    images[0].save(
        out, save_all=True, append_images=images[1:], duration=80, loop=0, optimize=False
    )
    return used
