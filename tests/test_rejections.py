"""Counting what a secured fleet's router refused, from Zenoh's own log lines (as Zenoh
1.x writes them: with colour codes, a thread id, the certificate name of the link)."""

from __future__ import annotations

from alliance_net.bus.rejections import Refusals, classify

ZID = "b23506a794e33d16c046dd49928f18b7"
ACL = "\x1b[2mzenoh::net::routing::interceptor::access_control\x1b[0m\x1b[2m:\x1b[0m"


def _trace(thread: int, text: str) -> str:
    return f"\x1b[2m2026-12-15T08:37:36.3Z\x1b[0m \x1b[35mTRACE\x1b[0m rx-1 ThreadId({thread:02d}) {ACL} {text}\n"


def _denied(thread: int, who: str, what: str, key: str) -> str:
    return _trace(
        thread,
        f"{ZID} on Interface(lo)+CertCommonName({who})+Transport(Tls)+{ZID} is unauthorized"
        f" to {what} (ingress) on {key}",
    )


def _caching(thread: int, key: str) -> str:
    return _trace(thread, f"ACL (ingress): caching permissions for `{key}` ...")


HANDSHAKE = (
    "\x1b[2m2026-12-15T08:37:12.0Z\x1b[0m \x1b[33m WARN\x1b[0m acc-0 ThreadId(05) "
    "\x1b[2mzenoh_link_tls::unicast\x1b[0m\x1b[2m:\x1b[0m peer sent no certificates. Hint: "
    "increase the system open file limit.\n"
)


def test_a_denied_put_names_who_sent_what_on_which_key() -> None:
    line = _denied(9, "agent-r2-left", "Put", "alliance/lab/robot/r2-right/activity")
    assert classify(line, "alliance/lab") == "denied agent-r2-left put robot/r2-right/activity"
    assert classify(HANDSHAKE) == "handshake: peer sent no certificates"
    assert classify(_trace(9, "something else entirely")) is None


def test_the_access_controls_own_cache_filling_is_not_a_denied_message() -> None:
    r = Refusals("alliance/lab")
    lines = [
        # a member subscribes to the fleet: the cache fills for the key, with verdicts
        _caching(9, "alliance/lab"),
        _denied(9, "agent-r1", "Put", "alliance/lab"),
        _denied(9, "agent-r1", "Declare/Undeclare Liveliness Token", "alliance/lab"),
        # a rogue sends three forged messages: three denials
        *[_denied(8, "agent-r2-left", "Put", "alliance/lab/world/control")] * 3,
        HANDSHAKE,
        HANDSHAKE,
    ]
    for line in lines:
        r.feed(line)
    assert dict(r.counts) == {
        "denied agent-r2-left put world/control": 3,
        "handshake: peer sent no certificates": 2,
    }


def test_after_its_cache_is_filled_a_key_counts_every_denial_again() -> None:
    r = Refusals("alliance/lab")
    r.feed(_caching(4, "alliance/lab/chaos/world"))
    r.feed(_denied(4, "agent-r1", "Put", "alliance/lab/chaos/world"))  # (the cache)
    r.feed(_denied(4, "agent-r1", "Put", "alliance/lab/clock"))  # another key: a message
    r.feed(_denied(4, "agent-r1", "Put", "alliance/lab/chaos/world"))  # a message now
    assert dict(r.counts) == {
        "denied agent-r1 put clock": 1,
        "denied agent-r1 put chaos/world": 1,
    }


def test_under_access_control_the_sender_is_the_keys_one_publisher() -> None:
    """A member holding r2-left's certificate may publish only under robot/r2-left/ (the
    access control sees to it), but its attachment may name anyone: a secured bus takes
    the key's owner as the sender, and counts the mismatch."""
    from alliance_net.bus.base import Member
    from alliance_net.bus.memory import MemoryBus, MemoryHub
    from alliance_net.keys import Keys, key_owner
    from alliance_net.messages import Activity

    assert key_owner("robot/r2-left/activity") == "r2-left"
    assert key_owner("world/r1/sense") == key_owner("clock") == "world"
    assert key_owner("host/hostB/status") == "hostB"
    assert key_owner("stats/agent/r1") == "r1"
    assert key_owner("world/control") is None and key_owner("chaos/world") is None

    hub, keys = MemoryHub(), Keys("auth")
    rx = MemoryBus(hub, keys, Member("agent", "r1"))
    liar = MemoryBus(hub, keys, Member("agent", "r2-right"))  # its attachment says r2-right
    heard: list[str] = []
    rx.subscribe(keys.key("robot/*/activity"), Activity, lambda _k, _m, s: heard.append(s))
    msg = Activity(robot="r2-left", task="t", behavior_set="t")
    liar.publish(keys.activity("r2-left"), msg)
    rx.dispatch(1.0)
    rx.authenticated = True
    liar.publish(keys.activity("r2-left"), msg)
    rx.dispatch(1.0)
    assert heard == ["r2-right", "r2-left"]
    assert rx.counters["sender_replaced"] == 1


def test_a_denial_on_a_thread_where_a_cache_was_filled_long_before_counts() -> None:
    """Zenoh receives on several threads, and a rogue's message may be handled on one
    where another member's cache was filled for the same key earlier: its denial is a
    message (one of ten forged WorldControl went uncounted so, with eight threads). A
    filling is only the verdicts right after its caching line, each kind once."""
    r = Refusals("alliance/lab")
    key = "alliance/lab/world/control"
    r.feed(_caching(14, key))
    for kind in ("Query", "Put", "Declare/Undeclare Liveliness Token"):
        r.feed(_denied(14, "launcher", kind, key))  # the launcher's cache, filled
    r.feed(_trace(9, "something on another thread"))
    r.feed(_denied(9, "agent-r2-right", "Put", "alliance/lab/host/hostB/ctl"))
    r.feed(_denied(14, "agent-r2-right", "Put", key))  # the rogue's message, on thread 14
    r.feed(_caching(15, key))
    r.feed(_denied(15, "agent-r1", "Put", key))  # (the cache)
    r.feed(_denied(15, "agent-r1", "Put", key))  # the message that made it fill
    assert dict(r.counts) == {
        "denied agent-r2-right put host/hostB/ctl": 1,
        "denied agent-r2-right put world/control": 1,
        "denied agent-r1 put world/control": 1,
    }


def _line(level: str, thread: int, target: str, text: str) -> str:
    return (
        f"\x1b[2m2026-12-21T21:05:11.9Z\x1b[0m \x1b[34m{level}\x1b[0m acc-0 ThreadId({thread:02d})"
        f" \x1b[2m{target}\x1b[0m\x1b[2m:\x1b[0m {text}\n"
    )


TLS = "zenoh_link_tls::unicast"
ACCEPT = "zenoh_transport::unicast::establishment::accept"


def test_a_refused_login_is_counted_by_the_certificate_name_of_its_connection() -> None:
    """Zenoh says a login failed on the thread that accepted the connection, without
    saying whose; the TLS link said whose when it accepted it."""
    r = Refusals("alliance/lab")
    lines = [
        _line(
            "DEBUG",
            5,
            TLS,
            "Accepted TLS connection on 127.0.0.1:7447: 10.0.3.2:59770. "
            "Common Name: agent-r2.left.",
        ),
        _line(
            "DEBUG",
            6,
            TLS,
            "Accepted TLS connection on 127.0.0.1:7447: 10.0.3.2:59771. Common Name: world.",
        ),
        _line(
            "TRACE",
            5,
            ACCEPT,
            "Establishment Accept OpenSyn: tls/127.0.0.1:7447 => "
            "tls/10.0.3.2:59770. Received: TransportMessage { .. }",
        ),
        _line(
            "DEBUG",
            5,
            ACCEPT,
            "UsrPwd extension - Recv OpenSyn. Invalid password. at /src/usrpwd.rs:424.",
        ),
        _line(
            "TRACE",
            6,
            ACCEPT,
            "Establishment Accept InitSyn: tls/127.0.0.1:7447 => "
            "tls/10.0.3.2:59771. Received: TransportMessage { .. }",
        ),
        _line(
            "DEBUG",
            6,
            ACCEPT,
            "UsrPwd extension - Recv InitSyn. Expected extension. at /src/usrpwd.rs:380.",
        ),
    ]
    for line in lines:
        r.feed(line)
    assert dict(r.counts) == {
        "login agent-r2.left: wrong password": 1,
        "login world: no password": 1,
    }
