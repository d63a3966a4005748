"""A fleet across machines, written down: which host runs what, and how each reaches the
router (``alliance host DEPLOYMENT --name H`` on every host, ``alliance up DEPLOYMENT``).

A deployment is a TOML file::

    fleet = "lab"
    mission = "my_mission"      # an installed mission, or a mission file on every host
    out = "/srv/alliance/lab"   # each host's run directory (relative: to where it runs)
    secure = false              # true: mutual TLS and access control, credentials in `keys`
    keys = "lab-keys"           # the credentials folder on every host (alliance keys init)

    [router]
    host = "hostA"
    listen = "tcp/0.0.0.0:7447"

    [[hosts]]
    name = "hostA"
    address = "10.0.0.1"        # how the other hosts reach this one
    runs = ["world", "recorder"]

    [[hosts]]
    name = "hostB"
    robots = ["r1"]             # agents this host runs (spares too: started when added)
    connect = "tcp/10.0.0.1:7447"   # optional: the router as this host reaches it

Every process is a client of the one router. A host reaches it on ``connect`` if given;
the router's own host on loopback; any other host on the router host's ``address`` and the
router's port. Checked when loaded: one router, one world and one recorder, every robot
that starts with the mission on exactly one host (a spare on one, if it is to be added),
no host or robot named twice.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Literal

import msgspec

from alliance_net.bus.config import check_endpoint
from alliance_net.errors import ConfigError, field_error, load_toml
from alliance_net.keys import check_chunk

Name = Annotated[str, msgspec.Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")]
Role = Literal["world", "recorder"]


class RouterSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    host: Name
    listen: str = "tcp/0.0.0.0:7447"


class HostSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    name: Name
    address: str = ""
    """How the other hosts reach this one (an IP address or a host name)."""
    runs: tuple[Role, ...] = ()
    robots: tuple[Name, ...] = ()
    """The agents this host runs: from the start, or (spares) when a scenario adds one."""
    connect: str = ""
    """The router's endpoint as this host reaches it (default: see the module)."""


class DeploymentSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    fleet: Name
    mission: str
    router: RouterSpec
    hosts: tuple[HostSpec, ...]
    world: str = ""
    """A world (name or file) instead of the mission's own."""
    out: str = ""
    """Each host's run directory (default ``runs/<fleet>``)."""
    knowledge: str = ""
    """Where each host's agents keep their learned knowledge, kept from one run to the next
    (default ``<out>/knowledge``)."""
    secure: bool = False
    keys: str = ""
    lease_ms: Annotated[int, msgspec.Meta(ge=100, le=600_000)] = 1000


class Deployment:
    """A checked deployment file, with where each process runs."""

    def __init__(self, spec: DeploymentSpec, source: str) -> None:
        self.spec = spec
        self.source = source
        self.path = Path(source)

    @property
    def fleet(self) -> str:
        return self.spec.fleet

    @property
    def hosts(self) -> list[str]:
        return [h.name for h in self.spec.hosts]

    def host(self, name: str) -> HostSpec:
        for h in self.spec.hosts:
            if h.name == name:
                return h
        raise ValueError(f"{self.source}: no host {name!r} (hosts: {', '.join(self.hosts)})")

    def host_of(self, role: str, member: str) -> str:
        """The host that runs ``role``/``member`` (``agent``/robot, ``world``, ...)."""
        if role == "router":
            return self.spec.router.host
        for h in self.spec.hosts:
            if (role == "agent" and member in h.robots) or (role != "agent" and role in h.runs):
                return h.name
        raise ValueError(f"{self.source}: no host runs {role} {member!r}")

    def router_port(self) -> str:
        return self.spec.router.listen.rsplit(":", 1)[1]

    def connect(self, name: str) -> str:
        """The router's endpoint as host ``name`` reaches it."""
        h = self.host(name)
        if h.connect:
            return h.connect
        proto = self.spec.router.listen.split("/", 1)[0]
        if name == self.spec.router.host:
            return f"{proto}/127.0.0.1:{self.router_port()}"
        router_host = self.host(self.spec.router.host)
        return f"{proto}/{router_host.address}:{self.router_port()}"

    def out(self) -> Path:
        """This host's run directory."""
        return Path(self.spec.out or f"runs/{self.fleet}")

    def knowledge(self) -> Path:
        return Path(self.spec.knowledge) if self.spec.knowledge else self.out() / "knowledge"

    def with_keys(self, folder: str | os.PathLike[str]) -> Deployment:
        """This deployment with its credentials in ``folder`` on this host (its bundle)."""
        return Deployment(msgspec.structs.replace(self.spec, keys=str(folder)), self.source)

    def keys(self) -> Path | None:
        """The credentials folder on this host (None for an open fleet)."""
        return Path(self.spec.keys) if self.spec.secure else None

    def check_robots(self, robots: list[str], starting: list[str]) -> Deployment:
        """This deployment, checked against a mission's robots (see load_deployment)."""
        _check_robots(self.spec, self.source, robots, starting)
        return self

    def router_addresses(self) -> list[str]:
        """Every address by which a host of the deployment reaches the router: loopback on
        its own host, its host's ``address``, each ``connect`` (what the router's
        certificate, the only one that serves, must be valid for)."""
        found = ["127.0.0.1", self.host(self.spec.router.host).address]
        for h in self.spec.hosts:
            if h.connect:
                found.append(h.connect.split("/", 1)[1].rsplit(":", 1)[0].strip("[]"))
        return [a for a in dict.fromkeys(found) if a]

    def members_of(self, name: str) -> list[str]:
        """The credential names of what host ``name`` runs: its daemon, its agents (spares
        too), the world and the recorder if they are its, the router if it is its; and the
        launcher and the chaos controller on the recorder's host, where ``alliance up`` and
        ``alliance chaos --attach`` are run."""
        from alliance_net.bus.credentials import member_name

        h = self.host(name)
        members = [member_name("host", name)]
        if self.spec.router.host == name:
            members.append("router")
        members += list(h.runs)
        if "recorder" in h.runs:
            members += ["launcher", "chaos"]
        members += [member_name("agent", r) for r in h.robots]
        return members


def load_deployment(
    path: str | os.PathLike[str],
    robots: list[str] | None = None,
    starting: list[str] | None = None,
) -> Deployment:
    """Read and check a deployment file: a robot it places must be one of ``robots`` (the
    mission's, spares included), and each of ``starting`` (those that run from the start)
    must be on a host; a spare left out cannot be added. Errors name the file and field."""
    source = str(path)
    data = load_toml(path, "deployment")
    try:
        spec = msgspec.convert(data, DeploymentSpec)
    except msgspec.ValidationError as exc:
        raise field_error(source, exc) from None
    _check(spec, source, robots, starting)
    return Deployment(spec, source)


def _check(
    spec: DeploymentSpec, source: str, robots: list[str] | None, starting: list[str] | None
) -> None:
    def fail(field: str, expected: str) -> None:
        raise ConfigError(source, field, expected)

    if not spec.hosts:
        fail("hosts", "at least one [[hosts]] table")
    names = [h.name for h in spec.hosts]
    for i, h in enumerate(spec.hosts):
        if h.name in names[:i]:
            fail(f"hosts[{i}].name", f"a name no other host has ({h.name!r} is given twice)")
        if h.connect:
            try:
                check_endpoint(h.connect, "connect")
            except ValueError as exc:
                fail(f"hosts[{i}].connect", str(exc))
    try:
        check_endpoint(spec.router.listen, "listen")
    except ValueError as exc:
        fail("router.listen", str(exc))
    if not spec.router.listen.startswith(("tcp/", "tls/", "quic/")):
        fail("router.listen", "a tcp/, tls/ or quic/ endpoint with a port")
    if spec.router.host not in names:
        fail("router.host", f"one of the hosts ({', '.join(names)})")
    router_host = spec.hosts[names.index(spec.router.host)]
    for i, h in enumerate(spec.hosts):
        if h.name != spec.router.host and not h.connect and not router_host.address:
            fail(
                f"hosts[{names.index(router_host.name)}].address",
                f"the router host's address, which {h.name} connects to (or give "
                f"hosts[{i}].connect)",
            )
    for role in ("world", "recorder"):
        where = [h.name for h in spec.hosts if role in h.runs]
        if len(where) != 1:
            fail("hosts[].runs", f"{role!r} on exactly one host (it is on {where or 'none'})")
    placed: dict[str, str] = {}
    for i, h in enumerate(spec.hosts):
        for j, r in enumerate(h.robots):
            check_chunk(r, "robot id")
            if r in placed:
                fail(f"hosts[{i}].robots[{j}]", f"{r!r} on one host only (also on {placed[r]})")
            placed[r] = h.name
    if spec.secure and not spec.keys:
        fail("keys", "the credentials folder (secure = true needs it)")
    _check_robots(spec, source, robots, starting)


def _check_robots(
    spec: DeploymentSpec, source: str, robots: list[str] | None, starting: list[str] | None
) -> None:
    """Every robot placed is one of ``robots``; every one of ``starting`` is placed."""
    placed = {r for h in spec.hosts for r in h.robots}
    for i, h in enumerate(spec.hosts):
        for j, r in enumerate(h.robots):
            if robots is not None and r not in robots:
                raise ConfigError(
                    source,
                    f"hosts[{i}].robots[{j}]",
                    f"a robot of the mission ({', '.join(robots)})",
                )
    missing = [r for r in starting or () if r not in placed]
    if missing:
        raise ConfigError(
            source, "hosts[].robots", f"every robot of the mission on a host; not placed: {missing}"
        )
