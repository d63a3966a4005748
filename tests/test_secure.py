"""A secured fleet (``alliance up --secure``: mutual TLS on every link, credentials made
for the run, access control by certificate name) admits only its own processes, each
only in its own name. A rogue on the same machine connects to the endpoint in fleet.json
four ways (plain TCP; TLS with the fleet's public authority certificate but no
certificate of its own; TLS with a certificate of another authority; TLS with a valid
certificate of another robot) and tries the attacks of an open fleet: activity in a
robot's name, a pause of the world, a body removed, a transport fault on every frame.
None of it reaches the fleet."""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from alliance_net.bus.credentials import make_fleet_keys
from alliance_net.keys import Keys
from alliance_net.messages import (
    Activity,
    Clock,
    FaultDirective,
    WorldControl,
    WorldFault,
)
from alliance_net.record import Record
from alliance_net.waiting import wait_until
from tests.fleet_helpers import assert_no_fleet_process_left, finish, meta, start_up
from tests.rogue_client import attack, session


def _refused(open_session: Callable[[], zenoh.Session], keys: Keys) -> int:
    """What a rogue sees that the fleet may refuse at the handshake: nothing, or no
    session at all (the tokens it saw, else)."""
    try:
        s = open_session()
    except zenoh.ZError:
        return 0
    try:
        return attack(s, keys, seconds=2.0)
    finally:
        s.close()  # type: ignore[no-untyped-call]


@pytest.mark.slow
def test_a_secured_fleet_admits_none_of_a_rogues_messages(tmp_path: Path) -> None:
    out = tmp_path / "secure"
    proc = start_up(out, "--secure", "--time-scale", "1", "--duration", "25")
    other = tmp_path / "other-authority"
    make_fleet_keys(other, "elsewhere", ["r2-right"])
    try:
        assert wait_until(lambda: meta(out).get("state") == "running", 120.0)
        info = meta(out)
        endpoint = info["connect"][0]
        assert endpoint.startswith("tls/")
        keys = Keys(info["fleet"])
        ca = str(out / "keys" / "ca.pem")
        ports = endpoint.split("/", 1)[1]
        own = out / "keys"
        cert = (str(own / "agent-r2-left.pem"), str(own / "agent-r2-left.key"))
        password = (own / "agent-r2-left.password").read_text().strip()
        foreign = (str(other / "agent-r2-right.pem"), str(other / "agent-r2-right.key"))
        attempts: dict[str, Callable[[], zenoh.Session]] = {
            "tcp": lambda: session(f"tcp/{ports}"),
            "tls without a certificate": lambda: session(endpoint, ca),
            "tls with another authority's certificate": lambda: session(endpoint, ca, *foreign),
            # r2-left's valid certificate, but not its password (user-password
            # authentication on top of TLS), or a wrong one
            "a valid certificate without the password": lambda: session(endpoint, ca, *cert),
            "a valid certificate with a wrong password": lambda: session(
                endpoint, ca, *cert, "agent-r2-left", "guess"
            ),
        }
        seen = {what: _refused(how, keys) for what, how in attempts.items()}
        assert seen == dict.fromkeys(seen, 0), seen  # no member's token reached the rogue
        # a rogue holding r2-left's certificate and password is a member: it sees the
        # tokens, but the fleet's access control takes nothing from it that is not r2-left's
        assert _refused(lambda: session(endpoint, ca, *cert, "agent-r2-left", password), keys) > 0
        _code, text = finish(proc, 180.0)  # the mission need not complete in 25 s
        assert "secured: mutual TLS on every link" in text
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert_no_fleet_process_left(out)
    rec = Record(out)
    spoofed = [m for _e, m in rec.messages(Activity) if getattr(m, "task", "") == "spoofed-task"]
    paused = [m for _e, m in rec.messages(WorldControl) if getattr(m, "paused", None)]
    rogue_faults = [
        m for _e, m in rec.messages(WorldFault, FaultDirective) if "rogue" in getattr(m, "id", "")
    ]
    assert (spoofed, paused, rogue_faults) == ([], [], [])
    clocks = [m.sim_time for _e, m in rec.messages(Clock) if isinstance(m, Clock)]
    assert clocks and max(clocks) >= 20.0  # the world ran on: never paused
