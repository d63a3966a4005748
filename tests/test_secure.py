"""A secured fleet (``alliance up --secure``: mutual TLS on every link, credentials made
for the run, access control by certificate name) admits only its own processes, each
only in its own name. A rogue on the same machine connects to the endpoint in fleet.json
four ways (plain TCP; TLS with the fleet's public authority certificate but no
certificate of its own; TLS with a certificate of another authority; TLS with a valid
certificate of another robot) and tries the attacks of an open fleet: activity in a
robot's name, a pause of the world, a body removed, a transport fault on every frame.
None of it reaches the fleet."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path

import zenoh

from alliance_net.bus.credentials import make_fleet_keys
from alliance_net.codec import encode
from alliance_net.keys import Keys
from alliance_net.messages import (
    Activity,
    Clock,
    FaultDirective,
    Scope,
    WorldControl,
    WorldFault,
)
from alliance_net.record import Record
from alliance_net.waiting import wait_until
from tests.fleet_helpers import assert_no_fleet_process_left, finish, meta, start_up


def _session(
    endpoint: str, tls: dict[str, str | bool], user: str = "", password: str = ""
) -> zenoh.Session:
    zc = zenoh.Config()
    zc.insert_json5("mode", '"peer"')
    zc.insert_json5("listen/endpoints", "[]")
    zc.insert_json5("connect/endpoints", json.dumps([endpoint]))
    zc.insert_json5("scouting/multicast/enabled", "false")
    for k, v in tls.items():
        zc.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    if user:
        zc.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        zc.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return zenoh.open(zc)


def _refused(open_session: Callable[[], zenoh.Session], keys: Keys) -> int:
    """What a rogue sees that the fleet refuses at the handshake: nothing, or no session."""
    try:
        session = open_session()
    except zenoh.ZError:
        return 0
    return _attack(session, keys)


def _attack(session: zenoh.Session, keys: Keys) -> int:
    """Publish the attacks for 2 s; returns how many liveliness tokens of the fleet the
    rogue could see (a member sees them all)."""
    forged = Activity(
        robot="r2-right", task="spoofed-task", behavior_set="spoofed-task", seq=1, sim_time=1.0
    )
    pause = WorldControl(paused=True)
    remove = WorldFault(id="rogue-remove", kind="remove_body", robot="r2-left")
    drop = FaultDirective(
        id="rogue-drop", kind="drop", scope=Scope(keys=keys.key("world/*/sense")), probability=1.0
    )
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        session.put(keys.activity("r2-right"), encode(forged), attachment=b"agent/r2-right")
        session.put(keys.world_control, encode(pause), attachment=b"launcher/launcher")
        session.put(keys.chaos_world, encode(remove), attachment=b"launcher/launcher")
        session.put(keys.chaos, encode(drop), attachment=b"launcher/launcher")
        time.sleep(0.1)
    return len(list(session.liveliness().get(keys.key("**"), timeout=1.0)))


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
        seen = {
            "tcp": _attack(_session(f"tcp/{ports}", {}), keys),
            "tls without a certificate": _attack(
                _session(endpoint, {"root_ca_certificate": ca}), keys
            ),
            "tls with another authority's certificate": _attack(
                _session(
                    endpoint,
                    {
                        "root_ca_certificate": ca,
                        "connect_certificate": str(other / "agent-r2-right.pem"),
                        "connect_private_key": str(other / "agent-r2-right.key"),
                        "enable_mtls": True,
                    },
                ),
                keys,
            ),
        }
        # a valid certificate of r2-left's, but not its password (user-password
        # authentication on top of TLS)
        stolen_cert = {
            "root_ca_certificate": ca,
            "connect_certificate": str(out / "keys" / "agent-r2-left.pem"),
            "connect_private_key": str(out / "keys" / "agent-r2-left.key"),
            "enable_mtls": True,
        }
        seen["a valid certificate without the password"] = _refused(
            lambda: _session(endpoint, stolen_cert), keys
        )
        seen["a valid certificate with a wrong password"] = _refused(
            lambda: _session(endpoint, stolen_cert, "agent-r2-left", "guess"), keys
        )
        assert seen == dict.fromkeys(seen, 0), seen  # no member's token reached the rogue
        # a rogue holding r2-left's certificate and password is a member: it sees the
        # tokens, but the fleet's access control takes nothing from it that is not r2-left's
        password = (out / "keys" / "agent-r2-left.password").read_text().strip()
        insider = _session(endpoint, stolen_cert, "agent-r2-left", password)
        assert _attack(insider, keys) > 0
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
