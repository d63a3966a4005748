"""Counting what a secured fleet's router refused: failed TLS handshakes and messages its
access control denied.

Zenoh does not tell the application about either; it logs them. So the router process
(``alliance router``, the one place every message of a routed fleet passes) sends Zenoh's
log into a pipe of its own and reads it: a WARN of the TLS link on accepting a connection
is a rejected handshake, and a TRACE of the access control saying "is unauthorized to
Put (ingress) on KEY" is a denied message, with the certificate name it came with. The
rest of the log goes on to where it went before.

:class:`Refusals` is the pure part (log lines in, counts out); :class:`LogTap` is the
pipe and its reader thread.
"""

from __future__ import annotations

import os
import re
import threading
from collections import Counter
from typing import IO

ZENOH_LOG = (
    "warn,zenoh::net::routing::interceptor::access_control=trace,"
    "zenoh_link_tls::unicast=debug,zenoh_transport::unicast::establishment::accept=trace"
)
"""The Zenoh log levels the router asks for (``RUST_LOG``): warnings; the access
control's decisions (it logs an allowed key once, when it caches it; a denied message
every time); the TLS link's accepted connections, with the certificate name of each; and
the steps of accepting a session (a few lines per connection), where a failed password
login is told, on the thread that accepted that connection."""

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_DENIED = re.compile(
    r"CertCommonName\((?P<who>[^)]*)\).*? is unauthorized to (?P<what>[A-Za-z/ ]+?)"
    r" \(ingress\) on (?P<key>\S+)"
)
_DENIED_ANYONE = re.compile(
    r" is unauthorized to (?P<what>[A-Za-z/ ]+?) \(ingress\) on (?P<key>\S+)"
)
_HANDSHAKE = re.compile(r"WARN .*zenoh_link_tls::unicast: (?P<why>[^.]*)")
_ACCEPTED = re.compile(
    r"ThreadId\((?P<thread>\d+)\).*zenoh_link_tls::unicast: Accepted TLS connection on \S+:"
    r" (?P<remote>\S+?)\.\s+Common Name: (?P<who>[^\s]*?)\.?\s*$"
)
_ESTABLISHING = re.compile(
    r"ThreadId\((?P<thread>\d+)\).*establishment::accept: Establishment Accept \w+: \S+ =>"
    r" \w+/(?P<remote>\S+?)\.\s"
)
_LOGIN = re.compile(
    r"ThreadId\((?P<thread>\d+)\).*establishment::accept: UsrPwd extension - Recv \w+\."
    r" (?P<why>[^.]*)"
)
LOGIN_WHY = {"Expected extension": "no password", "Invalid password": "wrong password"}
"""Zenoh's words for a refused login, and ours."""


_CACHING = re.compile(
    r"ThreadId\((?P<thread>\d+)\).*ACL \((?P<dir>ingress|egress)\): caching permissions for"
    r" `(?P<key>[^`]*)`"
)
_THREAD = re.compile(r"ThreadId\((?P<thread>\d+)\)")
_VERDICT = re.compile(
    r" is (?:un)?authorized to (?P<what>[A-Za-z/ ]+?) \((?P<dir>ingress|egress)\) on (?P<key>\S+)"
)


def classify(line: str, prefix: str = "") -> str | None:
    """What a Zenoh log line says was refused: ``handshake: <why>``, ``denied <who>
    <what> <key>`` (the key relative to ``prefix``), or None for any other line."""
    text = _ANSI.sub("", line)
    m = _DENIED.search(text)
    if m is not None:
        return f"denied {m['who']} {m['what'].lower()} {_relative(m['key'], prefix)}"
    m = _DENIED_ANYONE.search(text)
    if m is not None:
        return f"denied ? {m['what'].lower()} {_relative(m['key'], prefix)}"
    m = _HANDSHAKE.search(text)
    if m is not None:
        return f"handshake: {m['why'].strip()}"
    return None


class Refusals:
    """Counts what a stream of Zenoh log lines says was refused. When the access control
    first meets a key (for a subject, in one direction) it fills its cache: it logs
    "ACL (ingress): caching permissions for `KEY`" and then, on the same thread and at
    once, its verdict on each kind of message for that key, denials among them, though no
    such message came. Those verdicts are not counted: after a caching line, the lines of
    that thread that are verdicts on that key in that direction, each kind once, are the
    cache's. Any other line of the thread ends the filling (it is synchronous, so nothing
    else is logged on the thread meanwhile), and so does a kind met twice; every later
    denial is a message that came and was dropped.

    (Before, the filling ended only at a denial on another key on the same thread: a
    denial that Zenoh handled on a thread where some other member's cache had been filled
    for the same key, long before, was taken for the cache's, and one of ten forged
    messages went uncounted once Zenoh received on eight threads.)"""

    def __init__(self, prefix: str = "") -> None:
        self.prefix = prefix
        self.counts: Counter[str] = Counter()
        self._remote_of: dict[str, str] = {}
        """Per thread: the remote address of the connection it last worked on."""
        self._name_of: dict[str, str] = {}
        """Per remote address: the certificate name its TLS link came with."""
        self._filling: dict[str, tuple[str, str, set[str]]] = {}
        """Per thread: the cache being filled (direction, key, the kinds it has given)."""

    def feed(self, line: str) -> str | None:
        text = _ANSI.sub("", line)
        if self._login(text):
            return None
        m = _LOGIN.search(text)
        if m is not None:
            who = self._name_of.get(self._remote_of.get(m["thread"], ""), "?")
            login = f"login {who}: {LOGIN_WHY.get(m['why'].strip(), m['why'].strip())}"
            self.counts[login] += 1
            return login
        m = _CACHING.search(text)
        if m is not None:
            self._filling[m["thread"]] = (m["dir"], m["key"], set())
            return None
        t = _THREAD.search(text)
        if t is not None and t["thread"] in self._filling:
            direction, key, kinds = self._filling.pop(t["thread"])
            v = _VERDICT.search(text)
            if (
                v is not None
                and (v["dir"], v["key"]) == (direction, key)
                and v["what"] not in kinds
            ):
                kinds.add(v["what"])
                self._filling[t["thread"]] = (direction, key, kinds)
                return None  # the cache being filled, not a message
        what = classify(text, self.prefix)
        if what is None:
            return None
        self.counts[what] += 1
        return what

    def _login(self, text: str) -> bool:
        """Follow which connection each thread accepts (a login is refused on the thread
        that accepted its connection, in a line that does not say which)."""
        m = _ACCEPTED.search(text)
        if m is not None:
            if len(self._name_of) > 4096:  # connections come and go: keep the recent ones
                self._name_of.clear()
            self._name_of[m["remote"]] = m["who"]
            self._remote_of[m["thread"]] = m["remote"]
            return True
        m = _ESTABLISHING.search(text)
        if m is not None:
            self._remote_of[m["thread"]] = m["remote"]
            return True
        return False


def since(now: dict[str, int], then: dict[str, int]) -> dict[str, int]:
    """The counts of ``now`` made after ``then`` (counts only grow), zeros left out."""
    return {k: n - then.get(k, 0) for k, n in now.items() if n > then.get(k, 0)}


def _relative(key: str, prefix: str) -> str:
    head = prefix.rstrip("/") + "/"
    return key[len(head) :] if prefix and key.startswith(head) else key


def is_trace(line: str) -> bool:
    """A line the tap reads and does not pass on: the access control's and the session
    establishment's traces, the TLS link's debug lines."""
    text = _ANSI.sub("", line)
    return " TRACE " in text or " DEBUG " in text


class LogTap:
    """Zenoh's log (this process's stdout) through a pipe: each line is counted by
    :func:`classify`, and every line but the access control's traces is written on to
    the stdout of before. Start it before Zenoh logs anything."""

    def __init__(self, prefix: str = "") -> None:
        self.refusals = Refusals(prefix)
        self._lock = threading.Lock()
        self._out: IO[bytes] | None = None

    def start(self) -> None:
        read_fd, write_fd = os.pipe()
        saved = os.dup(1)
        os.dup2(write_fd, 1)
        os.close(write_fd)
        self._out = os.fdopen(saved, "wb", buffering=0)
        threading.Thread(target=self._read, args=(read_fd,), name="zenoh-log", daemon=True).start()

    def _read(self, fd: int) -> None:
        with os.fdopen(fd, "rb") as pipe:
            for raw in pipe:
                line = raw.decode("utf-8", "replace")
                with self._lock:
                    self.refusals.feed(line)
                if not is_trace(line) and self._out is not None:
                    self._out.write(raw)

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self.refusals.counts)
