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
from collections.abc import Iterable, Mapping
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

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


def _general_names(hosts: Iterable[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for h in dict.fromkeys(hosts):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return names


def _authority(folder: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    path = folder / "ca.key"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no authority key here (it stays in the folder alliance keys init made)"
        )
    ca_key = serialization.load_pem_private_key(path.read_bytes(), None)
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise ValueError(f"{path}: not an elliptic-curve key")
    return ca_key, x509.load_pem_x509_certificate((folder / "ca.pem").read_bytes())


def _certify(
    folder: Path,
    member: str,
    serves: Iterable[str] | None,
    ca: tuple[ec.EllipticCurvePrivateKey, x509.Certificate],
) -> None:
    """A new key and certificate for ``member``. ``serves``: the addresses it accepts
    links on (its certificate may serve, and is valid for those names only); None: it
    only connects, and its certificate is for client authentication alone, with no
    address, so that no client takes it for a server's."""
    ca_key, ca_cert = ca
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    usages = [ExtendedKeyUsageOID.CLIENT_AUTH]
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(member))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
    )
    if serves is not None:
        usages.insert(0, ExtendedKeyUsageOID.SERVER_AUTH)
        names = _general_names(serves)
        if names:
            builder = builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
    cert = builder.add_extension(x509.ExtendedKeyUsage(usages), critical=False).sign(
        ca_key, hashes.SHA256()
    )
    _write_key(folder / f"{member}.key", key)
    (folder / f"{member}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def issue(
    folder: Path,
    members: Iterable[str],
    hosts: Iterable[str] = ("127.0.0.1",),
    servers: Mapping[str, Iterable[str]] | None = None,
) -> None:
    """A certificate for each member, signed by the folder's authority. ``servers``: the
    members that accept links, each with the addresses it listens on; the others' are for
    client authentication only. None (a fleet on one machine, where every member may
    listen for its peers): every member serves, on ``hosts`` and ``localhost``."""
    ca = _authority(folder)
    for m in members:
        if servers is None:
            serves: Iterable[str] | None = ["localhost", *hosts]
        else:
            serves = servers.get(m)
        _certify(folder, m, serves, ca)


def serves_on(cert_file: Path) -> list[str] | None:
    """The addresses a member's certificate may serve on, or None if it is for client
    authentication only."""
    cert = x509.load_pem_x509_certificate(cert_file.read_bytes())
    try:
        usage = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    except x509.ExtensionNotFound:
        usage = None
    try:
        alt = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        alt = None
    if usage is not None and ExtendedKeyUsageOID.SERVER_AUTH not in usage:
        return None
    if alt is None:
        return [] if usage is not None else None
    return [str(n.value) for n in alt]


def rotate(folder: Path, member: str) -> None:
    """A new key, certificate and password for one member, valid as its old certificate
    was (the same addresses, the same use); the old key and password are overwritten and
    the member's line of ``users.txt`` replaced. The old certificate stays signed until it
    expires (Zenoh's TLS has no revocation list), but it is useless without its password:
    a process accepting links (the router) that has reloaded ``users.txt`` refuses it."""
    cert_file = folder / f"{member}.pem"
    if not cert_file.is_file():
        known = sorted(p.stem for p in folder.glob("*.pem") if p.stem != "ca")
        raise FileNotFoundError(f"{cert_file}: no member {member!r} here (members: {known})")
    serves = serves_on(cert_file)
    _certify(folder, member, serves, _authority(folder))
    password = secrets.token_urlsafe(24)
    _write_secret(folder / f"{member}.password", password + "\n")
    users = folder / "users.txt"
    lines = users.read_text().splitlines() if users.is_file() else []
    kept = [ln for ln in lines if ln.split(":", 1)[0] != member]
    _write_secret(users, "".join(f"{ln}\n" for ln in [*kept, f"{member}:{password}"]))


ROLES = ("world", "recorder", "launcher", "router", "chaos")


def make_fleet_keys(
    folder: Path,
    fleet: str,
    robots: Iterable[str],
    hosts: Iterable[str] = ("127.0.0.1",),
    daemons: Iterable[str] = (),
    servers: Mapping[str, Iterable[str]] | None = None,
) -> list[str]:
    """An authority, a certificate for every member of a fleet of ``robots`` (and of the
    host daemons ``daemons`` of a deployment), and the fleet's access control
    (``acl.json``); returns the members. ``servers``: see :func:`issue`."""
    ids, names = list(robots), list(daemons)
    init_authority(folder, fleet)
    members = [
        *ROLES,
        *(member_name("agent", r) for r in ids),
        *(member_name("host", h) for h in names),
    ]
    issue(folder, members, hosts, servers)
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
    - a delete is allowed only where its sender may publish (no member deletes on another's
      key);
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
            "messages": ["put", "delete", "liveliness_token", *OTHER_MESSAGES],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        },
        {
            "id": "router-relays",
            "messages": ["put", "delete", "liveliness_token", *OTHER_MESSAGES],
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
                "messages": ["put", "delete"],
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


PUBLIC = ("ca.pem", "acl.json")
"""What every host of a secured fleet holds: the authority's certificate and the access
control."""


def bundle(folder: Path, members: Iterable[str], out: Path, users: bool = False) -> list[str]:
    """Copy into ``out`` (a new or empty folder) what one host needs: :data:`PUBLIC`, and
    each of ``members``' certificate, key and password; ``users.txt`` only if ``users``
    (the host that accepts links: the router's). Never the authority's key. Returns the
    file names, each private one readable by its owner only."""
    wanted = [*PUBLIC, *(f"{m}{ext}" for m in members for ext in (".pem", ".key", ".password"))]
    if users:
        wanted.append("users.txt")
    missing = [f for f in wanted if not (folder / f).is_file()]
    if missing:
        raise FileNotFoundError(
            f"{folder}: no {', '.join(missing)} (was it made with alliance keys init for this"
            " deployment?)"
        )
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out}: not a new or empty folder")
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(out, 0o700)
    for f in wanted:
        data = (folder / f).read_bytes()
        if f in PUBLIC or f.endswith(".pem"):
            (out / f).write_bytes(data)
        else:
            fd = os.open(out / f, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
    return wanted
