"""How a process opens its Zenoh session: explicit, validated, overridable per fleet."""

from __future__ import annotations

import ipaddress
import json
import re
import socket
from pathlib import Path
from typing import Annotated, Literal

import msgspec


class BusConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The Zenoh session of one process.

    Defaults suit a fleet on one machine: peer mode, listening on a free loopback port,
    multicast scouting off (peers find each other by connecting to ``connect`` and by
    gossip), and a 1 s lease so a frozen process is noticed in about a second.
    """

    mode: Literal["peer", "client", "router"] = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    connect: tuple[str, ...] = ()
    listen_or_free: bool = False
    """When a ``listen`` port is taken, listen on a free one instead of failing (the
    ports a launcher gives the members of a fleet of peers: see
    :func:`alliance_app.up.mesh_endpoints`)."""
    multicast_scouting: bool = False
    gossip: bool = True
    lease_ms: Annotated[int, msgspec.Meta(ge=100, le=600_000)] = 1000
    keep_alive: Annotated[int, msgspec.Meta(ge=1, le=100)] = 4
    """Keep-alive messages per lease."""
    congestion: Literal["per-key", "block", "drop"] = "per-key"
    """When the transmit queue towards a peer is full (a frozen or unreachable one):
    ``per-key`` drops what a later message replaces (sensor frames, traces, world state,
    statistics: :data:`alliance_net.schema.DROP_WHEN_CONGESTED`) and waits on the rest
    (nothing of the ALLIANCE broadcasts, commands or control is lost); ``block`` waits on
    everything, ``drop`` drops anything."""
    faults: bool = True
    """Apply the fleet's transport fault directives (off only to measure the layer's cost)."""
    tls_ca: str = ""
    """The fleet authority's certificate (PEM file). With it every link is mutual TLS: a
    process is admitted only with a certificate the authority signed, and every endpoint
    must be ``tls/...``."""
    tls_cert: str = ""
    """This process's certificate (PEM file), signed by the fleet's authority."""
    tls_key: str = ""
    """This process's private key (PEM file)."""
    acl: str = ""
    """Zenoh access control (JSON) this process applies to what it receives, by the
    certificate name of the sender (a secured fleet's ``acl.json``)."""
    user: str = ""
    """Zenoh user-password authentication: this process's user name (its member name)."""
    password: str = ""
    users_file: str = ""
    """The fleet's user:password dictionary: a process that accepts links (a peer or the
    router) admits only a user it names, with that password."""

    def __post_init__(self) -> None:
        if self.tls_ca:
            if not (self.tls_cert and self.tls_key):
                raise ValueError("mutual TLS needs this process's certificate and key too")
            for e in (*self.listen, *self.connect):
                if not e.startswith("tls/"):
                    raise ValueError(f"endpoint {e!r}: a secured fleet's endpoints are tls/...")

    def zenoh_settings(self) -> dict[str, str]:
        """The Zenoh configuration keys this sets, as JSON5 values."""
        tls: dict[str, str] = {}
        if self.tls_ca:
            base = "transport/link/tls/"
            tls = {
                base + "root_ca_certificate": json.dumps(self.tls_ca),
                base + "listen_certificate": json.dumps(self.tls_cert),
                base + "listen_private_key": json.dumps(self.tls_key),
                base + "connect_certificate": json.dumps(self.tls_cert),
                base + "connect_private_key": json.dumps(self.tls_key),
                base + "enable_mtls": "true",
            }
            if self.acl:
                tls["access_control"] = self.acl
        if self.user:
            base = "transport/auth/usrpwd/"
            tls[base + "user"] = json.dumps(self.user)
            tls[base + "password"] = json.dumps(self.password)
        if self.users_file:
            tls["transport/auth/usrpwd/dictionary_file"] = json.dumps(self.users_file)
        return tls | {
            "mode": json.dumps(self.mode),
            "listen/endpoints": json.dumps(list(self.listen)),
            "connect/endpoints": json.dumps(list(self.connect)),
            "scouting/multicast/enabled": json.dumps(self.multicast_scouting),
            "scouting/gossip/enabled": json.dumps(self.gossip),
            "transport/link/tx/lease": str(self.lease_ms),
            "transport/link/tx/keep_alive": str(self.keep_alive),
        }


PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe", "vsock", "serial")
"""The link protocols a Zenoh endpoint may name."""
_HOST_PORT = re.compile(r"^(\[[0-9a-fA-F:]+\]|[^:/\s]+):(\d{1,5})(#.*)?$")


def check_endpoint(text: str, option: str) -> str:
    """``text`` if it is a Zenoh endpoint (``tcp/192.168.1.10:7447``); else a ValueError
    that names the option, the value and what was expected."""
    proto, sep, address = text.partition("/")
    expected = (
        "expected <protocol>/<address>, e.g. tcp/192.168.1.10:7447 or tcp/0.0.0.0:0 "
        f"(protocols: {', '.join(PROTOCOLS)})"
    )
    if not sep or not address or proto not in PROTOCOLS:
        raise ValueError(f"{option} {text!r}: {expected}")
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        m = _HOST_PORT.match(address)
        if m is None or int(m.group(2)) > 65535:
            raise ValueError(f"{option} {text!r}: expected {proto}/<host>:<port>, port 0 to 65535")
    return text


def default_listen(connect: tuple[str, ...] | list[str]) -> str:
    """Where a process listens when not told: on loopback for a fleet on this machine;
    with an endpoint on another host to connect to, on the address this machine uses to
    reach that host (so that peers there can connect back to it), or on every interface
    when that cannot be told. Port 0: a free one."""
    for endpoint in connect:
        proto, _, address = endpoint.partition("/")
        m = _HOST_PORT.match(address)
        if proto not in ("tcp", "tls", "quic") or m is None:
            continue
        host, port = m.group(1).strip("[]"), int(m.group(2))
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except OSError:
            return f"{proto}/0.0.0.0:0"
        family, _t, _p, _c, sockaddr = infos[0]
        if ipaddress.ip_address(sockaddr[0]).is_loopback:
            continue
        try:
            with socket.socket(family, socket.SOCK_DGRAM) as s:
                s.connect(sockaddr)  # no packet is sent: this only picks the route
                local = s.getsockname()[0]
        except OSError:
            return f"{proto}/0.0.0.0:0"
        return f"{proto}/[{local}]:0" if ":" in local else f"{proto}/{local}:0"
    return "tcp/127.0.0.1:0"


def with_keys(config: BusConfig, folder: str, name: str) -> BusConfig:
    """``config`` secured with the fleet credentials in ``folder`` (see
    :mod:`alliance_net.bus.credentials`) of member ``name``: its tcp endpoints become tls."""
    import os.path

    for f in ("ca.pem", f"{name}.pem", f"{name}.key"):
        if not os.path.isfile(os.path.join(folder, f)):
            raise ValueError(f"--keys {folder!r}: no {f} (make them with alliance keys init)")

    def tls(endpoints: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(
            "tls/" + e.removeprefix("tcp/") if e.startswith("tcp/") else e for e in endpoints
        )

    acl = os.path.join(folder, "acl.json")
    password = os.path.join(folder, f"{name}.password")
    users = os.path.join(folder, "users.txt")
    return msgspec.structs.replace(
        config,
        listen=tls(config.listen),
        connect=tls(config.connect),
        tls_ca=os.path.join(folder, "ca.pem"),
        tls_cert=os.path.join(folder, f"{name}.pem"),
        tls_key=os.path.join(folder, f"{name}.key"),
        acl=Path(acl).read_text() if os.path.isfile(acl) else "",
        user=name if os.path.isfile(password) else "",
        password=Path(password).read_text().strip() if os.path.isfile(password) else "",
        users_file=users if os.path.isfile(users) and config.mode != "client" else "",
    )


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/<host>:<port>`` endpoint on a port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port = s.getsockname()[1]
    return f"tcp/{host}:{port}"
