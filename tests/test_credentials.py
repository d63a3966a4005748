"""A secured fleet's credentials, with real Zenoh sessions over real TLS links on
loopback: certificates by role (only the router's may serve), a host's bundle, rotating
one member's credentials, deletes only on a member's own keys, and the router counting
what it refused per run, failed logins by member name."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import msgspec
import pytest
import zenoh

from alliance_net.bus.config import BusConfig, free_tcp_endpoint, with_keys
from alliance_net.bus.credentials import make_fleet_keys, rotate, serves_on
from alliance_net.bus.zenoh_bus import BusOpenError, open_session
from alliance_net.codec import Decoder
from alliance_net.keys import Keys
from alliance_net.launcher import Processes
from alliance_net.messages import BusStats
from alliance_net.waiting import wait_until

APP = [sys.executable, "-m", "alliance_app"]
FLEET = "credtest"
ROBOTS = ["r1", "r2"]


def _deployment(tmp: Path) -> Path:
    path = tmp / "deploy.toml"
    path.write_text(
        f'fleet = "{FLEET}"\nmission = "box_pushing"\nsecure = true\nkeys = "{tmp / "keys"}"\n'
        '[router]\nhost = "hostA"\n'
        '[[hosts]]\nname = "hostA"\naddress = "10.9.0.1"\nruns = ["world", "recorder"]\n'
        '[[hosts]]\nname = "hostB"\nrobots = ["r2-left"]\n'
        '[[hosts]]\nname = "hostC"\nrobots = ["r2-right"]\n'
    )
    return path


def _alliance(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*APP, *args], capture_output=True, text=True, timeout=120, cwd=cwd, check=False
    )


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A deployment-style set: the router's certificate serves on loopback, no other."""
    folder = tmp_path_factory.mktemp("creds") / "keys"
    make_fleet_keys(folder, FLEET, ROBOTS, servers={"router": ["localhost", "127.0.0.1"]})
    return folder


def _listen(folder: Path, member: str, endpoint: str) -> zenoh.Session:
    return open_session(
        with_keys(BusConfig(mode="router", listen=(endpoint,)), str(folder), member)
    )


def _connect(folder: Path, member: str, endpoint: str, **changes: str) -> zenoh.Session:
    config = with_keys(BusConfig(mode="client", connect=(endpoint,)), str(folder), member)
    return open_session(msgspec.structs.replace(config, **changes) if changes else config)


def _tls() -> str:
    return "tls/" + free_tcp_endpoint().removeprefix("tcp/")


def test_only_the_routers_certificate_may_serve(keys: Path) -> None:
    assert serves_on(keys / "router.pem") == ["localhost", "127.0.0.1"]
    for member in ("world", "launcher", "agent-r1"):
        assert serves_on(keys / f"{member}.pem") is None, member
    # a robot's certificate presented as the router's: the client refuses the link
    endpoint = _tls()
    rogue = _listen(keys, "agent-r1", endpoint)
    try:
        with pytest.raises(BusOpenError):
            _connect(keys, "world", endpoint)
    finally:
        rogue.close()  # type: ignore[no-untyped-call]
    # the router's own, on the same kind of endpoint: admitted
    endpoint = _tls()
    router = _listen(keys, "router", endpoint)
    try:
        _connect(keys, "world", endpoint).close()  # type: ignore[no-untyped-call]
    finally:
        router.close()  # type: ignore[no-untyped-call]


def test_on_one_machine_every_member_may_serve_on_loopback(tmp_path: Path) -> None:
    make_fleet_keys(tmp_path / "k", FLEET, ROBOTS)
    assert serves_on(tmp_path / "k" / "agent-r1.pem") == ["localhost", "127.0.0.1"]


def test_a_robot_hosts_bundle_holds_its_own_credentials_and_no_secret_of_the_fleet(
    tmp_path: Path,
) -> None:
    deploy = _deployment(tmp_path)
    made = _alliance("keys", "init", "--deployment", str(deploy))  # the folder from the file
    assert made.returncode == 0, made.stderr
    assert (tmp_path / "keys" / "ca.key").is_file()
    bundles = {}
    for host in ("hostA", "hostB", "hostC"):
        out = tmp_path / f"bundle-{host}"
        r = _alliance(
            "keys",
            "bundle",
            str(tmp_path / "keys"),
            "--deployment",
            str(deploy),
            "--host",
            host,
            "--out",
            str(out),
        )
        assert r.returncode == 0, r.stderr
        bundles[host] = sorted(p.name for p in out.iterdir())
    assert bundles["hostB"] == sorted(
        ["ca.pem", "acl.json"]
        + [
            f"{m}{e}"
            for m in ("host-hostB", "agent-r2-left")
            for e in (".pem", ".key", ".password")
        ]
    )
    assert "users.txt" in bundles["hostA"] and "router.key" in bundles["hostA"]
    for files in bundles.values():
        assert "ca.key" not in files
    assert "users.txt" not in bundles["hostB"] + bundles["hostC"]
    mode = os.stat(tmp_path / "bundle-hostB" / "agent-r2-left.key").st_mode & 0o777
    assert mode == 0o600
    # the router's certificate is valid for the address the other hosts reach it by
    assert "10.9.0.1" in (serves_on(tmp_path / "bundle-hostA" / "router.pem") or [])
    again = _alliance(
        "keys",
        "bundle",
        str(tmp_path / "keys"),
        "--deployment",
        str(deploy),
        "--host",
        "hostB",
        "--out",
        str(tmp_path / "bundle-hostB"),
    )
    assert again.returncode == 2 and "not a new or empty folder" in again.stderr


def test_a_systemd_unit_runs_the_daemon_from_the_deployments_folder_with_its_bundle(
    tmp_path: Path,
) -> None:
    deploy = _deployment(tmp_path)
    r = _alliance(
        "host", str(deploy), "--name", "hostB", "--keys", "/etc/alliance/bundle", "--systemd-unit"
    )
    assert r.returncode == 0, r.stderr
    unit = r.stdout
    assert f"WorkingDirectory={tmp_path}" in unit
    assert "Restart=on-failure" in unit
    start = next(ln for ln in unit.splitlines() if ln.startswith("ExecStart="))
    assert start.split()[1:] == [
        "-m", "alliance_app", "host", str(deploy), "--name", "hostB", "--keys",
        "/etc/alliance/bundle",
    ]  # fmt: skip
    assert Path(start.removeprefix("ExecStart=").split()[0]) == Path(sys.executable)
    assert "WantedBy=multi-user.target" in unit


def test_rotating_a_member_drops_its_old_password(tmp_path: Path) -> None:
    folder = tmp_path / "keys"
    make_fleet_keys(folder, FLEET, ROBOTS, servers={"router": ["localhost", "127.0.0.1"]})
    old_password = (folder / "agent-r1.password").read_text().strip()
    old_cert = (folder / "agent-r1.pem").read_bytes()
    rotate(folder, "agent-r1")
    assert (folder / "agent-r1.pem").read_bytes() != old_cert
    assert serves_on(folder / "agent-r1.pem") is None  # the same use as before
    users = (folder / "users.txt").read_text().splitlines()
    assert sum(1 for u in users if u.startswith("agent-r1:")) == 1
    assert f"agent-r1:{old_password}" not in users
    endpoint = _tls()
    router = _listen(folder, "router", endpoint)  # started after: it reads the new users.txt
    try:
        with pytest.raises(BusOpenError):
            _connect(folder, "agent-r1", endpoint, password=old_password)
        _connect(folder, "agent-r1", endpoint).close()  # type: ignore[no-untyped-call]
        _connect(folder, "agent-r2", endpoint).close()  # type: ignore[no-untyped-call]
    finally:
        router.close()  # type: ignore[no-untyped-call]
    with pytest.raises(FileNotFoundError, match="no member 'agent-r9'"):
        rotate(folder, "agent-r9")


def test_a_member_may_delete_only_on_its_own_keys(keys: Path) -> None:
    endpoint = _tls()
    k = Keys(FLEET)
    router = _listen(keys, "router", endpoint)
    world = _connect(keys, "world", endpoint)
    r1 = _connect(keys, "agent-r1", endpoint)
    r2 = _connect(keys, "agent-r2", endpoint)
    deleted: list[str] = []
    lock = threading.Lock()

    def on_sample(s: zenoh.Sample) -> None:
        if s.kind == zenoh.SampleKind.DELETE:
            with lock:
                deleted.append(str(s.key_expr))

    sub = world.declare_subscriber(k.key("robot/**"), on_sample)
    try:
        # r1 deletes on r2's key (refused) and on its own (allowed), until the world has
        # seen its own delete; r2's key must never be among what the world saw deleted
        def own_delete_seen() -> bool:
            r1.delete(k.activity("r2"))
            r1.delete(k.activity("r1"))
            with lock:
                return k.activity("r1") in deleted

        assert wait_until(own_delete_seen, 30.0)
        r2.delete(k.activity("r2"))  # its owner may
        assert wait_until(lambda: k.activity("r2") in deleted, 30.0)
        with lock:
            first_r2 = deleted.index(k.activity("r2"))
            assert all(d != k.activity("r2") for d in deleted[:first_r2])
            assert deleted.count(k.activity("r2")) == 1, deleted
    finally:
        sub.undeclare()  # type: ignore[no-untyped-call]
        for s in (r1, r2, world, router):
            s.close()  # type: ignore[no-untyped-call]


class _Router:
    """``alliance router --keys --fleet`` in a process of its own, and what it publishes."""

    def __init__(self, folder: Path, out: Path) -> None:
        self.endpoint = _tls()
        self.processes = Processes("router-test", out, [], APP)
        self.child = self.processes.start(
            "router",
            "router",
            [*APP, "router", "--listen", self.endpoint, "--keys", str(folder), "--fleet", FLEET],
        )
        self.processes.wait_ready(self.child, "router listening on", 60.0)
        self.folder = folder
        self.stats: list[BusStats] = []
        self._decoder = Decoder(BusStats)
        self._lock = threading.Lock()
        self.observer = _connect(folder, "recorder", self.endpoint)
        self._sub = self.observer.declare_subscriber(
            Keys(FLEET).stats("router", "router"), self._on_stats
        )

    def _on_stats(self, s: zenoh.Sample) -> None:
        msg = self._decoder.decode(s.payload.to_bytes())
        if msg is not None:
            with self._lock:
                self.stats.append(msg)

    def last(self) -> BusStats | None:
        with self._lock:
            return self.stats[-1] if self.stats else None

    def close(self) -> None:
        self._sub.undeclare()  # type: ignore[no-untyped-call]
        self.observer.close()  # type: ignore[no-untyped-call]
        self.processes.stop_all()


@pytest.fixture
def router(keys: Path, tmp_path: Path) -> Iterator[_Router]:
    r = _Router(keys, tmp_path)
    try:
        yield r
    finally:
        r.close()


def _refused_login(folder: Path, endpoint: str, member: str, password: str) -> None:
    with pytest.raises(BusOpenError):
        if password:
            _connect(folder, member, endpoint, password=password)
        else:
            _connect(folder, member, endpoint, user="", password="")


def test_the_router_counts_per_run_failed_logins_by_member_name(router: _Router) -> None:
    folder, endpoint = router.folder, router.endpoint
    # before any run: a stolen certificate without its password; not a run's
    _refused_login(folder, endpoint, "agent-r2", "")
    assert router.last() is None  # nothing published between runs
    launcher = _connect(folder, "launcher", endpoint)
    token = launcher.liveliness().declare_token(Keys(FLEET).alive("launcher", "launcher"))
    try:
        # the run's start: zeros, published
        assert wait_until(lambda: router.last() is not None, 30.0)
        first = router.stats[0]
        assert first.rejected == {} and first.counters == {"rejected": 0}
        _refused_login(folder, endpoint, "agent-r1", "")
        _refused_login(folder, endpoint, "agent-r1", "not-the-password")
        _refused_login(folder, endpoint, "world", "not-the-password")

        def counted() -> dict[str, int]:
            last = router.last()
            return dict(last.rejected) if last is not None else {}

        want = {
            "login agent-r1: no password": 1,
            "login agent-r1: wrong password": 1,
            "login world: wrong password": 1,
        }
        assert wait_until(lambda: counted() == want, 30.0), counted()
    finally:
        token.undeclare()  # type: ignore[no-untyped-call]
        launcher.close()  # type: ignore[no-untyped-call]
    # the run's end: its last word, final
    assert wait_until(lambda: (m := router.last()) is not None and m.final, 30.0)
    log = Path(router.child.log.name).read_text()
    assert "handshake" not in json.dumps([m.rejected for m in router.stats]), log[-2000:]


def test_a_router_that_cannot_start_says_why(tmp_path: Path) -> None:
    processes = Processes("router-test", tmp_path, [], APP)
    child = processes.start(
        "router",
        "router",
        [*APP, "router", "--listen", _tls(), "--keys", str(tmp_path / "nowhere"), "--fleet", FLEET],
    )
    try:
        with pytest.raises(RuntimeError, match=r"the router ended with status 2: .*no ca\.pem"):
            processes.wait_ready(child, "router listening on", 60.0)
    finally:
        processes.stop_all()
