"""A fleet's credentials for mutual TLS: one certificate authority, and a certificate and
key per member (``world``, ``recorder``, ``launcher``, ``router``, ``agent-<robot>``), all
in one folder. Zenoh's TLS links then admit only processes holding a certificate the
fleet's authority signed, both ways (``enable_mtls``).

Files: ``ca.pem``, ``ca.key`` (the authority; it signs more members later),
``<member>.pem`` / ``<member>.key`` (keys readable by their owner only),
``<member>.password`` and ``users.txt`` (Zenoh's user-password authentication on top of
the certificates: a link is admitted only with a user and password the fleet made), and
``acl.json``: Zenoh access control that every member applies to what it receives, by the
sender's certificate name, so that an authenticated member still cannot speak for
another (:func:`fleet_acl`).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import secrets
from collections.abc import Iterable
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

VALID_DAYS = 365


def member_name(role: str, member: str) -> str:
    """The credential file stem of a bus member: its role, ``agent-<robot>`` or
    ``host-<name>`` (a host daemon of a deployment)."""
    if role in ("agent", "host"):
        return f"{role}-{member}"
    return role


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _name(common: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])


def init_authority(folder: Path, fleet: str) -> None:
    """Make the fleet's certificate authority in ``folder`` (refused if one is there)."""
    folder.mkdir(parents=True, exist_ok=True)
    if (folder / "ca.pem").exists():
        raise FileExistsError(f"{folder / 'ca.pem'}: the fleet already has an authority")
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(f"{fleet} fleet authority"))
        .issuer_name(_name(f"{fleet} fleet authority"))
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .sign(key, hashes.SHA256())
    )
    _write_key(folder / "ca.key", key)
    (folder / "ca.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def issue(folder: Path, members: Iterable[str], hosts: Iterable[str] = ("127.0.0.1",)) -> None:
    """A certificate for each member, signed by the folder's authority, valid for the
    addresses ``hosts`` (IPs or names) it listens on."""
    ca_key = serialization.load_pem_private_key((folder / "ca.key").read_bytes(), None)
    ca = x509.load_pem_x509_certificate((folder / "ca.pem").read_bytes())
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise ValueError(f"{folder / 'ca.key'}: not an elliptic-curve key")
    names: list[x509.GeneralName] = [x509.DNSName("localhost")]
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    now = datetime.datetime.now(datetime.UTC)
    for m in members:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(_name(m))
            .issuer_name(ca.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(ca_key, hashes.SHA256())
        )
        _write_key(folder / f"{m}.key", key)
        (folder / f"{m}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))


ROLES = ("world", "recorder", "launcher", "router", "chaos")


def make_fleet_keys(
    folder: Path,
    fleet: str,
    robots: Iterable[str],
    hosts: Iterable[str] = ("127.0.0.1",),
    daemons: Iterable[str] = (),
) -> list[str]:
    """An authority, a certificate for every member of a fleet of ``robots`` (and of the
    host daemons ``daemons`` of a deployment), and the fleet's access control
    (``acl.json``); returns the members."""
    ids, names = list(robots), list(daemons)
    init_authority(folder, fleet)
    members = [
        *ROLES,
        *(member_name("agent", r) for r in ids),
        *(member_name("host", h) for h in names),
    ]
    issue(folder, members, hosts)
    write_passwords(folder, members)
    (folder / "acl.json").write_text(json.dumps(fleet_acl(fleet, ids, names), indent=1))
    return members


def write_passwords(folder: Path, members: Iterable[str]) -> None:
    """Zenoh user-password credentials on top of the certificates: ``<member>.password``
    (its own, for the process that runs it) and ``users.txt`` (every member's
    ``user:password``, for the router and the peers that accept links)."""
    lines = []
    for m in members:
        password = secrets.token_urlsafe(24)
        _write_secret(folder / f"{m}.password", password + "\n")
        lines.append(f"{m}:{password}\n")
    _write_secret(folder / "users.txt", "".join(lines))


def _write_secret(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


OTHER_MESSAGES = (
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_query",
    "declare_liveliness_subscriber",
)


def fleet_acl(fleet: str, robots: Iterable[str], daemons: Iterable[str] = ()) -> dict[str, object]:
    """Zenoh access control for a secured fleet, applied by every member to what reaches
    it, by the certificate name of the link it came on:

    - only the world publishes frames, the clock, state, truth and world events;
    - only agent X publishes under ``robot/X/``;
    - only the launcher and the chaos role publish under ``chaos/`` and ``world/control``,
      and send requests to the host daemons (``host/*/ctl``);
    - only host daemon H reports on ``host/H/status``;
    - each member publishes its own statistics and declares its own liveliness token;
    - the router (whose links carry everyone's messages when the fleet runs through it)
      is trusted: the router itself applies these rules to its clients.

    Anything else (subscriptions, queries, replies) is allowed among members; every
    message from outside the fleet is denied."""
    p = f"alliance/{fleet}"
    own: dict[str, list[str]] = {
        "world": [f"{p}/world/**", f"{p}/clock", f"{p}/stats/world/**"],
        "recorder": [f"{p}/stats/recorder/**"],
        "launcher": [
            f"{p}/chaos/**",
            f"{p}/world/control",
            f"{p}/host/*/ctl",
            f"{p}/launcher/**",
            f"{p}/stats/launcher/**",
        ],
        "chaos": [f"{p}/chaos/**", f"{p}/world/control", f"{p}/host/*/ctl", f"{p}/stats/chaos/**"],
    }
    alive = {
        "world": [f"{p}/alive/world/**"],
        "recorder": [f"{p}/alive/recorder/**"],
        "launcher": [f"{p}/alive/launcher/**"],
        "chaos": [f"{p}/alive/chaos/**"],
    }
    for r in robots:
        own[member_name("agent", r)] = [f"{p}/robot/{r}/**", f"{p}/stats/agent/{r}"]
        alive[member_name("agent", r)] = [f"{p}/alive/agent/{r}"]
    for h in daemons:
        own[member_name("host", h)] = [f"{p}/host/{h}/status", f"{p}/stats/host/{h}"]
        alive[member_name("host", h)] = [f"{p}/alive/host/{h}"]
    members = [*own, "router"]
    rules: list[dict[str, object]] = [
        {
            "id": "members-subscribe-and-query",
            "messages": list(OTHER_MESSAGES),
            "flows": ["ingress", "egress"],
            "permission": "allow",
            "key_exprs": [f"{p}/**"],
        },
        {
            "id": "anything-out",
            "messages": ["put", "liveliness_token", *OTHER_MESSAGES],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        },
        {
            "id": "router-relays",
            "messages": ["put", "liveliness_token", *OTHER_MESSAGES],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": ["**"],
        },
    ]
    policies: list[dict[str, object]] = [
        {
            "id": "members",
            "rules": ["members-subscribe-and-query", "anything-out"],
            "subjects": members,
        },
        {"id": "router", "rules": ["router-relays"], "subjects": ["router"]},
    ]
    for name, keys in own.items():
        rules.append(
            {
                "id": f"put-{name}",
                "messages": ["put"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": keys,
            }
        )
        rules.append(
            {
                "id": f"alive-{name}",
                "messages": ["liveliness_token"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": alive[name],
            }
        )
        policies.append(
            {"id": f"own-{name}", "rules": [f"put-{name}", f"alive-{name}"], "subjects": [name]}
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": m, "cert_common_names": [m]} for m in members],
        "policies": policies,
    }
