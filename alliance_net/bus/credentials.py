"""A fleet's credentials for mutual TLS: one certificate authority, and a certificate and
key per member (``world``, ``recorder``, ``launcher``, ``router``, ``agent-<robot>``), all
in one folder. Zenoh's TLS links then admit only processes holding a certificate the
fleet's authority signed, both ways (``enable_mtls``).

Files: ``ca.pem``, ``ca.key`` (the authority; it signs more members later), and
``<member>.pem`` / ``<member>.key``. Keys are written readable by their owner only.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from collections.abc import Iterable
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

VALID_DAYS = 365


def member_name(role: str, member: str) -> str:
    """The credential file stem of a bus member: its role, or ``agent-<robot>``."""
    return f"agent-{member}" if role == "agent" else role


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


def make_fleet_keys(
    folder: Path, fleet: str, robots: Iterable[str], hosts: Iterable[str] = ("127.0.0.1",)
) -> None:
    """An authority and a certificate for every member of a fleet of ``robots``."""
    init_authority(folder, fleet)
    roles = ["world", "recorder", "launcher", "router", "chaos"]
    issue(folder, [*roles, *(member_name("agent", r) for r in robots)], hosts)
