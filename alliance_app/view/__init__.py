"""``alliance view``: the team in the browser, from a record or live from a running fleet.

A small HTTP server (the standard library's, on loopback by default) serves one page
(``static/index.html`` and ``static/view.js``: plain JavaScript and a canvas, nothing
fetched from elsewhere, so it works offline) and the run as an append-only list of events
(:class:`alliance_app.scene.SceneBuilder`): the layout, each body as first seen, each
world snapshot with the robots' IR readings, each change of active behavior set, each
decision tick's motivations, the ground truth, faults and membership changes.

- ``GET /events?since=N`` answers ``{"live": bool, "next": M, "more": bool, "events":
  [...], "colours": {...}}``, the events from N on (at most :data:`PAGE` of them; ``more``:
  whether more are waiting), and the colours to draw them in; the page asks again from
  ``next``. With ``&wait=S`` (live), an answer that would have no events waits up to S
  seconds (at most :data:`MAX_WAIT`) for the next one, so that a frame reaches the page as
  soon as the server has it.
- ``GET /status`` answers ``{"live", "events", "frames", "t"}``.

The colours are the ones every figure of the report uses (:mod:`alliance_app.colours`,
through :class:`~alliance_app.scene.Scene`): ``sets`` (behavior set → colour), ``tasks``
(task → its base colour), ``idle`` (no set active), ``unknown``, and ``named`` (robot →
the colour it is named after, for robots named so). The page never computes a colour.

A replay reads the record once. With ``attach`` the server joins the fleet's Zenoh
network as an observer (faults off, not a member anyone sees), described by the run
directory's ``fleet.json``, and feeds the builder from the bus as the recorder would; the
controller's fault log is read again from ``fleet.json`` every second. It stays live while
``fleet.json`` says the fleet is running, and serves what it saw after that.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlparse

import msgspec

from alliance_app.colours import IDLE_COLOUR, UNKNOWN_COLOUR, named_colour
from alliance_app.scene import Scene, SceneBuilder, build_scene, faults_of, load_run_world
from alliance_net.keys import Keys

log = logging.getLogger(__name__)

PAGE = 20000
"""Most events in one answer."""
MAX_WAIT = 5.0
"""Longest wall time, seconds, an answer waits for new events (``wait``)."""

STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/view.js": ("view.js", "text/javascript; charset=utf-8"),
}


class Source:
    """What the server shows: a builder, a lock around it, and whether it still grows."""

    def __init__(self, builder: SceneBuilder) -> None:
        self.builder = builder
        self.lock = threading.Lock()
        self.grew = threading.Condition(self.lock)
        """Notified whenever events may have been added (and when the source stops)."""
        self.live = False
        self._robots: set[str] = set()
        self._scanned = 0

    def page(self, since: int, wait: float = 0.0) -> dict[str, Any]:
        """The events from ``since`` on; with ``wait`` (seconds), while live and there are
        none yet, wait that long at most for some."""
        deadline = time.monotonic() + min(max(wait, 0.0), MAX_WAIT)
        with self.grew:
            while self.live and len(self.builder.events) <= since:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.grew.wait(left)
            all_events = self.builder.events
            events = all_events[since : since + PAGE]
            end = since + len(events)
            return {
                "live": self.live,
                "next": end,
                "more": end < len(all_events),
                "events": events,
                "colours": self.colours(),
            }

    def colours(self) -> dict[str, Any]:
        """The colours of the scene as it stands (call with the lock held)."""
        scene = self.builder.scene
        events = self.builder.events
        for e in events[self._scanned :]:
            if e["k"] == "body" and e["robot"]:
                self._robots.add(e["id"])
        self._scanned = len(events)
        robots = set(scene.sets) | self._robots
        return {
            "sets": scene.set_colours,
            "tasks": {t: scene.colour_of_task(t) for t in scene.tasks},
            "idle": IDLE_COLOUR,
            "unknown": UNKNOWN_COLOUR,
            "named": {r: c for r in sorted(robots) if (c := named_colour(r)) is not None},
        }

    def status(self) -> dict[str, Any]:
        with self.lock:
            scene = self.builder.scene
            return {
                "live": self.live,
                "events": len(self.builder.events),
                "frames": len(scene.frames),
                "t": scene.end,
            }

    def close(self) -> None:
        pass


class Replay(Source):
    def __init__(self, directory: Path) -> None:
        super().__init__(build_scene(directory))


class Live(Source):
    """A running fleet, followed on its own bus."""

    def __init__(
        self, directory: Path, fleet: str | None = None, connect: list[str] | None = None
    ) -> None:
        """Follow the fleet of run directory ``directory``: its name and endpoints from its
        ``fleet.json``, unless given (a launcher starting its own view knows them first)."""
        from alliance_net.bus.base import Member
        from alliance_net.bus.config import BusConfig
        from alliance_net.bus.zenoh_bus import ZenohBus
        from alliance_net.launcher import read_meta

        meta: dict[str, Any] = {"fleet": fleet, "connect": connect}
        if fleet is None or connect is None:
            meta_path = directory / "fleet.json"
            try:
                meta = read_meta(directory)
            except (OSError, msgspec.DecodeError) as exc:
                raise ValueError(
                    f"{meta_path}: cannot read the fleet's description ({exc})"
                ) from None
            connect = meta.get("connect")
            if not isinstance(connect, list) or not connect:
                raise ValueError(f"{meta_path}: field 'connect': expected the fleet's endpoints")
            if meta.get("state") not in ("starting", "running"):
                raise ValueError(
                    f"{meta_path}: the fleet is not running (state {meta.get('state')!r}); "
                    "replay its record with: alliance view " + str(directory)
                )
        self.directory = directory
        keys = Keys(str(meta["fleet"]))
        super().__init__(SceneBuilder(Scene(directory, load_run_world(directory)), keys))
        self.live = True
        self.bus = ZenohBus(
            keys,
            Member("viewer", f"view-{os.getpid()}"),
            BusConfig(connect=tuple(str(c) for c in connect), faults=False),
        )
        self.bus.subscribe_raw(keys.everything, self._on_message)
        self.bus.watch_members(self._on_join, self._on_leave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="view-bus", daemon=True)
        self._thread.start()

    def _on_message(self, key: str, payload: bytes, _sender: str) -> None:
        with self.grew:
            before = len(self.builder.events)
            self.builder.feed("msg", key, payload, time.time())
            if len(self.builder.events) > before:
                self.grew.notify_all()

    def _on_join(self, role: str, member: str) -> None:
        with self.grew:
            self.builder.feed("join", self.builder.keys.alive(role, member), b"", time.time())
            self.grew.notify_all()

    def _on_leave(self, role: str, member: str) -> None:
        with self.grew:
            self.builder.feed("leave", self.builder.keys.alive(role, member), b"", time.time())
            self.grew.notify_all()

    def _run(self) -> None:
        next_meta = 0.0
        while not self._stop.is_set():
            try:
                self.bus.dispatch(0.1)
            except Exception:  # the bus closed under us: stop following
                log.exception("view: bus dispatch failed")
                return
            if time.monotonic() >= next_meta:
                next_meta = time.monotonic() + 1.0
                self._read_meta()

    def _read_meta(self) -> None:
        from alliance_net.launcher import read_meta

        try:
            data = read_meta(self.directory)
        except (OSError, ValueError):  # not written yet, or mid-write: next second
            return
        with self.grew:
            self.builder.faults(faults_of(self.directory))
            self.live = data.get("state") in (None, "starting", "running")
            self.grew.notify_all()

    def close(self) -> None:
        with self.grew:
            self.live = False  # (an answer waiting for events returns now)
            self.grew.notify_all()
        self._stop.set()
        self._thread.join(timeout=5)
        self.bus.close()


def _handler(source: Source) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: Any) -> None:
            log.debug("view: " + format, *args)

        def _send(self, body: bytes, content_type: str, status: int = 200) -> None:
            self.send_response(status)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self) -> None:
            url = urlparse(self.path)
            if url.path in STATIC:
                name, kind = STATIC[url.path]
                body = resources.files("alliance_app.view").joinpath("static", name).read_bytes()
                self._send(body, kind)
            elif url.path == "/events":
                query = parse_qs(url.query)
                try:
                    since = max(0, int(query.get("since", ["0"])[0]))
                except ValueError:
                    error = b'{"error": "since: expected a whole number"}'
                    self._send(error, "application/json", 400)
                    return
                try:
                    wait = float(query.get("wait", ["0"])[0])
                    if not math.isfinite(wait):
                        raise ValueError
                except ValueError:
                    error = b'{"error": "wait: expected seconds, such as 1 or 0.5"}'
                    self._send(error, "application/json", 400)
                    return
                page = source.page(since, wait)
                self._send(msgspec.json.encode(page), "application/json")
            elif url.path == "/status":
                self._send(msgspec.json.encode(source.status()), "application/json")
            else:
                self._send(b"not found", "text/plain", 404)

    return Handler


class ViewServer:
    """The HTTP server of a view; ``port`` 0 takes a free one (see :attr:`url`)."""

    def __init__(self, source: Source, host: str = "127.0.0.1", port: int = 0) -> None:
        self.source = source
        self.httpd = ThreadingHTTPServer((host, port), _handler(source))
        self.httpd.daemon_threads = True
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host!s}:{port}/"

    def start(self) -> ViewServer:
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="view-http")
        self._thread.daemon = True
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.source.close()
