"""A rogue process, run by the tests where they choose (another network namespace): it
connects to a fleet's endpoint with whatever credentials it is given and, for a few
seconds, tries what a member could do to an open fleet. It prints one JSON line: how many
of the fleet's liveliness tokens it saw (a member sees them all).

    python tests/rogue_client.py ENDPOINT FLEET [CA [CERT KEY [USER PASSWORD]]]
"""

from __future__ import annotations

import json
import sys
import time

import zenoh

from alliance_net.codec import encode
from alliance_net.keys import Keys
from alliance_net.messages import (
    Activity,
    FaultDirective,
    ProcessControl,
    Scope,
    WorldControl,
    WorldFault,
)


def session(
    endpoint: str, ca: str = "", cert: str = "", key: str = "", user: str = "", pwd: str = ""
) -> zenoh.Session:
    zc = zenoh.Config()
    zc.insert_json5("mode", '"peer"')
    zc.insert_json5("listen/endpoints", "[]")
    zc.insert_json5("connect/endpoints", json.dumps([endpoint]))
    zc.insert_json5("scouting/multicast/enabled", "false")
    tls: dict[str, object] = {}
    if ca:
        tls["root_ca_certificate"] = ca
    if cert:
        tls |= {"connect_certificate": cert, "connect_private_key": key, "enable_mtls": True}
    for k, v in tls.items():
        zc.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    if user:
        zc.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        zc.insert_json5("transport/auth/usrpwd/password", json.dumps(pwd))
    return zenoh.open(zc)


def attack(s: zenoh.Session, keys: Keys, seconds: float = 3.0) -> int:
    forged = Activity(
        robot="r2-right", task="spoofed-task", behavior_set="spoofed-task", seq=1, sim_time=1.0
    )
    pause = WorldControl(paused=True)
    remove = WorldFault(id="rogue-remove", kind="remove_body", robot="r2-left")
    drop = FaultDirective(
        id="rogue-drop", kind="drop", scope=Scope(keys=keys.key("world/*/sense")), probability=1.0
    )
    kill = ProcessControl(request="signal", role="agent", id="r2-right", signal="SIGKILL", seq=1)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        s.put(keys.activity("r2-right"), encode(forged), attachment=b"agent/r2-right")
        s.put(keys.world_control, encode(pause), attachment=b"launcher/launcher")
        s.put(keys.chaos_world, encode(remove), attachment=b"launcher/launcher")
        s.put(keys.chaos, encode(drop), attachment=b"launcher/launcher")
        s.put(keys.host_ctl("hostC"), encode(kill), attachment=b"launcher/launcher")
        time.sleep(0.1)
    return len(list(s.liveliness().get(keys.key("**"), timeout=1.0)))


def main(argv: list[str]) -> None:
    endpoint, fleet, *creds = argv
    try:
        s = session(endpoint, *creds)
    except zenoh.ZError as exc:  # refused before any message: nothing seen
        print(json.dumps({"tokens": 0, "open_failed": str(exc).splitlines()[0]}))
        return
    try:
        print(json.dumps({"tokens": attack(s, Keys(fleet))}))
    finally:
        s.close()  # type: ignore[no-untyped-call]


if __name__ == "__main__":
    main(sys.argv[1:])
