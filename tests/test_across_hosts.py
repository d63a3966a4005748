"""A fleet across machines: three Linux network namespaces joined by veth pairs, hostA
(router, world, recorder) and hostB, hostC (one agent each), every process a client of
the router (``alliance router``, ``--mode client``). Real processes, real links; skipped,
with the reason, where namespaces cannot be made (not root, no ``ip``)."""

from __future__ import annotations

import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from alliance_app.down import ours
from alliance_app.report_text import rejections
from alliance_net.messages import (
    Activity,
    ActuatorCommand,
    FaultDirective,
    MotivationTrace,
    WorldControl,
    WorldFault,
    WorldTruth,
)
from alliance_net.record import Record

APP = [sys.executable, "-m", "alliance_app"]
PORT = 7447


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=20)


class Hosts:
    """Namespaces ``<tag>A``, ``<tag>B``, ``<tag>C``, ``<tag>D``; B, C and D each on a link
    of their own to A (10.<n>.1.0/24, 10.<n>.2.0/24, 10.<n>.3.0/24), A's addresses ending
    in .1 (D is where a rogue runs)."""

    def __init__(self, tag: str, net: int) -> None:
        self.tag, self.net = tag, net
        self.names = {h: f"{tag}{h}" for h in "ABCD"}
        self.procs: list[subprocess.Popen[bytes]] = []

    def make(self) -> None:
        for ns in self.names.values():
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        for k, h in ((1, "B"), (2, "C"), (3, "D")):
            a_end, h_end = f"{self.tag}a{k}", f"{self.tag}{h.lower()}{k}"
            _ip("link", "add", a_end, "type", "veth", "peer", "name", h_end)
            _ip("link", "set", a_end, "netns", self.names["A"])
            _ip("link", "set", h_end, "netns", self.names[h])
            _ip("-n", self.names["A"], "addr", "add", f"10.{self.net}.{k}.1/24", "dev", a_end)
            _ip("-n", self.names[h], "addr", "add", f"10.{self.net}.{k}.2/24", "dev", h_end)
            _ip("-n", self.names["A"], "link", "set", a_end, "up")
            _ip("-n", self.names[h], "link", "set", h_end, "up")

    def link(self, k: int, up: bool) -> None:
        _ip("-n", self.names["A"], "link", "set", f"{self.tag}a{k}", "up" if up else "down")

    def outage(self, k: int, after: float, length: float) -> None:
        """Link ``k`` down ``after`` s from now, for ``length`` s: the scenario's own times
        (the mission runs on meanwhile), not waits for a condition."""
        time.sleep(after)
        self.link(k, up=False)
        time.sleep(length)
        self.link(k, up=True)

    def run(self, host: str, args: list[str], log: Path) -> subprocess.Popen[bytes]:
        out = open(log, "ab")  # noqa: SIM115 - the process writes it until it ends
        p = subprocess.Popen(
            ["ip", "netns", "exec", self.names[host], *APP, *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "PYTHONHASHSEED": "0"},
        )
        out.close()
        self.procs.append(p)
        return p

    def stop_all(self) -> None:
        """End every process this test started, by its process group; then the namespaces
        (which removes the veth pairs with them)."""
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        deadline = time.monotonic() + 10
        for p in self.procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
        for ns in self.names.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2 (ip)")
    h = Hosts(f"an{os.getpid() % 10000}", 200 + os.getpid() % 50)
    try:
        h.make()
    except (subprocess.CalledProcessError, OSError) as exc:
        h.stop_all()
        pytest.skip(f"cannot make network namespaces here: {exc}")
    try:
        yield h
    finally:
        h.stop_all()


def _start_fleet(
    hosts: Hosts,
    tmp: Path,
    fleet: str,
    time_scale: float,
    duration: float,
    until_complete: bool = False,
) -> None:
    net = hosts.net
    router = f"tcp/0.0.0.0:{PORT}"
    hosts.run("A", ["router", "--listen", router], tmp / "router.log")
    on_a = ["--fleet", fleet, "--mode", "client", "--connect", f"tcp/127.0.0.1:{PORT}"]
    hosts.run("A", ["record", "--out", str(tmp), *on_a], tmp / "recorder.log")
    for host, k, robot in (("B", 1, "r2-left"), ("C", 2, "r2-right")):
        via = ["--fleet", fleet, "--mode", "client", "--connect", f"tcp/10.{net}.{k}.1:{PORT}"]
        hosts.run(host, ["agent", "box_pushing", "--robot", robot, *via], tmp / f"{robot}.log")
    hosts.run(
        "A",
        [
            "world",
            "box_pushing",
            *on_a,
            "--time-scale",
            str(time_scale),
            "--duration",
            str(duration),
            "--start-timeout",
            "60",
            *(["--stop-when-complete"] if until_complete else []),
        ],
        tmp / "world.log",
    )


def _world(hosts: Hosts) -> subprocess.Popen[bytes]:
    return hosts.procs[-1]


def _end_recorder(hosts: Hosts) -> None:
    """Stop the recorder (SIGTERM: it writes out what it holds) and wait for it."""
    recorder = hosts.procs[1]
    os.killpg(recorder.pid, signal.SIGTERM)
    recorder.wait(timeout=30)


def _wait_for_frames(log: Path, timeout: float = 90.0) -> None:
    """Until the agent writing ``log`` says its sensor frames arrive."""
    deadline = time.monotonic() + timeout
    while (
        "sensor frames arriving" not in log.read_text(errors="replace")
        and time.monotonic() < deadline
    ):
        time.sleep(0.2)  # polling the agent's log for its first frame


def _commands(rec: Record, robot: str) -> list[float]:
    return sorted(
        m.sim_time
        for _e, m in rec.messages(ActuatorCommand)
        if isinstance(m, ActuatorCommand) and m.robot == robot and m.seq >= 0
    )


def _longest_silence(rec: Record, robot: str, after: float = 1.0) -> tuple[float, float]:
    """The longest wall-clock time between two of ``robot``'s commands as the recorder
    received them (its commands from sim time ``after`` on, past the start), and the sim
    time of the command before it. A robot that stops receiving for a while and then works
    through the frames it missed shows no gap in sim time, only this one."""
    got = sorted(
        (e.t, m.sim_time)
        for e, m in rec.messages(ActuatorCommand)
        if isinstance(m, ActuatorCommand)
        and m.robot == robot
        and m.seq >= 0
        and m.sim_time >= after
    )
    a, b = max(itertools.pairwise(got), key=lambda ab: ab[1][0] - ab[0][0])
    return b[0] - a[0], a[1]


CUT = 12.0
"""Wall seconds hostC's link is down."""
TAKEOVER_BOUND = 8.0 + 3.0 + 1.0
"""Sim seconds from the cut-off robot's last claim within which the model has its teammate
take the silent end: φ (8 s: a claim that old no longer holds the teammate back), then the
crossing set's fast impatience (θ/δ_fast = 3 s), and a second for the frames in flight."""


@pytest.mark.exclusive
def test_a_link_cut_for_twelve_seconds_stalls_no_one_else_and_the_team_recovers(
    hosts: Hosts, tmp_path: Path
) -> None:
    """Real time (time scale 2): hostC's link goes down for 12 s once both agents command.
    The agent on hostB goes on commanding (its worst gap is printed; the stall this guards
    against was 8 s long) and takes the silent end within the model's bound; the recorder
    sees hostC's robot leave and come back; that robot commands again once the link is up;
    and the mission completes."""
    _start_fleet(hosts, tmp_path, "acrossB", time_scale=2.0, duration=300.0, until_complete=True)
    world = _world(hosts)
    log = tmp_path / "r2-right.log"
    _wait_for_frames(log)
    hosts.outage(2, after=3.0, length=CUT)
    world.wait(timeout=240)
    _end_recorder(hosts)
    rec = Record(tmp_path, "acrossB")
    left = _commands(rec, "r2-left")
    assert len(left) > 100
    worst = max(b - a for a, b in itertools.pairwise(left))
    print(f"r2-left's longest gap between two commands: {worst:.2f} sim s")
    assert worst < 1.0, f"r2-left stopped commanding for {worst:.2f} sim s"
    silent, at = _longest_silence(rec, "r2-left")
    print(f"r2-left's longest silence: {silent:.2f} wall s (after its command of sim {at:.2f} s)")
    assert silent < 3.0, f"r2-left went silent for {silent:.2f} wall s after sim {at:.2f} s"
    seen = [(kind, member) for _t, kind, role, member in rec.membership() if role == "agent"]
    assert ("leave", "r2-right") in seen
    after = seen[seen.index(("leave", "r2-right")) :]
    assert ("join", "r2-right") in after, seen
    right = _commands(rec, "r2-right")
    outage = max(itertools.pairwise(right), key=lambda ab: ab[1] - ab[0])
    print(f"r2-right: no command from sim {outage[0]:.1f} s to {outage[1]:.1f} s")
    assert right[-1] > outage[1], "r2-right did not command again after the link came back"
    # the takeover: r2-left claims r2-right's end within the model's bound of its silence
    takeover = next(
        (
            m.sim_time
            for _e, m in rec.messages(Activity)
            if isinstance(m, Activity)
            and m.robot == "r2-left"
            and m.task == "push-right"
            and m.sim_time > outage[0]
        ),
        None,
    )
    assert takeover is not None, "r2-left never took the right end"
    print(f"r2-left takes the right end {takeover - outage[0]:.2f} sim s after the cut")
    # (from r2-right's last command: its last claim was no later)
    assert takeover - outage[0] <= TAKEOVER_BOUND, (takeover, outage)
    truths = [m for _e, m in rec.messages(WorldTruth) if isinstance(m, WorldTruth)]
    done = next((t.sim_time for t in truths if t.complete), None)
    assert done is not None, "the mission did not complete"
    print(f"the mission completed at sim {done:.1f} s")


def _deployment(hosts: Hosts, tmp: Path, fleet: str) -> Path:
    net = hosts.net
    path = tmp / "deploy.toml"
    path.write_text(
        f'fleet = "{fleet}"\nmission = "box_pushing"\nout = "{tmp / "runs"}"\n'
        f'secure = true\nkeys = "{tmp / "keys"}"\n'
        f'[router]\nhost = "hostA"\nlisten = "tcp/0.0.0.0:{PORT}"\n'
        f'[[hosts]]\nname = "hostA"\naddress = "10.{net}.1.1"\nruns = ["world", "recorder"]\n'
        '[[hosts]]\nname = "hostB"\nrobots = ["r2-left"]\n'
        f'[[hosts]]\nname = "hostC"\nrobots = ["r2-right"]\nconnect = "tcp/10.{net}.2.1:{PORT}"\n'
    )
    return path


def _cli(hosts: Hosts, host: str, args: list[str], timeout: float) -> tuple[int, str]:
    return _in(hosts, host, [*APP, *args], timeout)


def _in(hosts: Hosts, host: str, argv: list[str], timeout: float) -> tuple[int, str]:
    p = subprocess.run(
        ["ip", "netns", "exec", hosts.names[host], *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "PYTHONHASHSEED": "0"},
    )
    return p.returncode, p.stdout + p.stderr


ROGUE = [sys.executable, str(Path(__file__).parent / "rogue_client.py")]


@pytest.mark.slow
def test_a_secured_deployment_through_host_daemons_on_three_hosts(
    hosts: Hosts, tmp_path: Path
) -> None:
    """``alliance host`` on each of hostA, hostB and hostC, each with its own bundle of
    credentials (``alliance keys bundle``: no authority key, and the fleet's passwords only
    on the router's host), ``alliance up DEPLOYMENT`` on hostA, every link mutual TLS: box
    pushing completes in lockstep (the router refusing nothing in that run) and the record holds
    every agent's traffic. Then in real time, ``alliance chaos box_seize --attach`` passes
    with the seize carried out by hostC's daemon, while a rogue in a fourth namespace
    attacks (without a certificate; with r2-left's valid one, without and then with its
    password) and gets nothing in, every attempt counted in that run's refusals;
    ``alliance down`` leaves no process on any host."""
    deploy = _deployment(hosts, tmp_path, "acrossD")
    keys = tmp_path / "keys"
    rogue_at = f"10.{hosts.net}.3.1"
    code, text = _cli(
        hosts,
        "A",
        ["keys", "init", str(keys), "--deployment", str(deploy), "--hosts", rogue_at],
        60,
    )
    assert code == 0, text
    # each host gets its bundle; the folder with the authority's key and every password is
    # then moved away, so the fleet runs from the bundles alone
    bundles = {h: tmp_path / f"bundle-{h}" for h in ("hostA", "hostB", "hostC")}
    for h, b in bundles.items():
        args = ["keys", "bundle", str(keys), "--deployment", str(deploy), "--host", h]
        code, text = _cli(hosts, "A", [*args, "--out", str(b)], 60)
        assert code == 0, text
        files = {p.name for p in b.iterdir()}
        assert "ca.key" not in files, (h, files)
        assert ("users.txt" in files) == (h == "hostA"), (h, files)
    authority = tmp_path / "authority"
    keys.rename(authority)
    keys = authority  # what a thief could have (the rogue's stolen certificates)
    daemons = {
        h: hosts.run(
            h[-1],
            ["host", str(deploy), "--name", h, "--keys", str(bundles[h])],
            tmp_path / f"{h}.log",
        )
        for h in ("hostA", "hostB", "hostC")
    }
    with_a = ["--keys", str(bundles["hostA"])]
    code, text = _cli(
        hosts,
        "A",
        ["up", str(deploy), "--time-scale", "0", "--duration", "300", "--run", "l", *with_a],
        600,
    )
    assert code == 0, text
    assert "secured: mutual TLS on every link" in text
    # no rogue in this run: the router counted nothing for it (the count is the run's)
    assert (
        "the router refused nothing during this run"
        in (tmp_path / "runs" / "l" / "summary.txt").read_text()
    )
    rec = Record(tmp_path / "runs" / "l", "acrossD")
    truths = [m for _e, m in rec.messages(WorldTruth) if isinstance(m, WorldTruth)]
    assert truths and truths[-1].complete
    for robot in ("r2-left", "r2-right"):
        acts = [m for _e, m in rec.messages(Activity) if getattr(m, "robot", "") == robot]
        traces = [m for _e, m in rec.messages(MotivationTrace) if getattr(m, "robot", "") == robot]
        assert acts and traces and _commands(rec, robot), f"{robot}: no traffic in the record"

    live = tmp_path / "runs" / "live"
    up = hosts.run(
        "A", ["up", str(deploy), "--time-scale", "2", "--run", "live", *with_a], tmp_path / "up"
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and '"state": "running"' not in (
        (live / "fleet.json").read_text() if (live / "fleet.json").is_file() else ""
    ):
        time.sleep(0.2)  # polling fleet.json for the running state
    endpoint = f"tls/{rogue_at}:{PORT}"
    seen = {}
    rogue = subprocess.Popen(
        [
            "ip",
            "netns",
            "exec",
            hosts.names["D"],
            *ROGUE,
            endpoint,
            "acrossD",
            str(keys / "ca.pem"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    code, text = _cli(hosts, "A", ["chaos", "box_seize", "--attach", str(live)], 600)
    seen["tls without a certificate"] = json.loads(rogue.communicate(timeout=60)[0])["tokens"]
    assert code == 0, text
    # a valid certificate of another robot, r2-left's, while forging r2-right's activity:
    # without r2-left's password, then with it
    creds = [str(keys / f) for f in ("ca.pem", "agent-r2-left.pem", "agent-r2-left.key")]
    _rc, out = _in(hosts, "D", [*ROGUE, endpoint, "acrossD", *creds], 60)
    seen["r2-left's certificate"] = json.loads(out.strip().splitlines()[-1])["tokens"]
    password = (keys / "agent-r2-left.password").read_text().strip()
    _rc, out = _in(hosts, "D", [*ROGUE, endpoint, "acrossD", *creds, "agent-r2-left", password], 60)
    seen["r2-left's certificate and password"] = json.loads(out.strip().splitlines()[-1])["tokens"]
    assert seen["tls without a certificate"] == seen["r2-left's certificate"] == 0, seen
    assert seen["r2-left's certificate and password"] > 0, seen
    faults = json.loads((live / "chaos.json").read_text())["faults"]
    assert [(f["kind"], f["host"]) for f in faults] == [("seize", "hostC")], faults
    # the seize's kill, and not the rogue's (its requests to hostC's daemon never reach it)
    assert (tmp_path / "hostC.log").read_text().count("SIGKILL to agent") == 1
    code, text = _cli(hosts, "A", ["down", str(live)], 120)
    assert code == 0 and "none left" in text, text
    up.wait(60)
    for h, p in daemons.items():
        assert p.wait(30) == 0, (h, (tmp_path / f"{h}.log").read_text()[-2000:])
    started = [
        p["pid"]
        for h in daemons
        for p in json.loads((tmp_path / "runs" / f"host-{h}.json").read_text())["processes"]
    ]
    assert started and not any(ours(p) for p in started)  # (one pid space for all hosts)
    rec = Record(live, "acrossD")
    spoofed = [m for _e, m in rec.messages(Activity) if getattr(m, "task", "") == "spoofed-task"]
    paused = [m for _e, m in rec.messages(WorldControl) if getattr(m, "paused", None)]
    rogue_faults = [
        m for _e, m in rec.messages(WorldFault, FaultDirective) if "rogue" in getattr(m, "id", "")
    ]
    assert (spoofed, paused, rogue_faults) == ([], [], [])
    refused = rejections(rec)  # what the router refused, counted and recorded
    assert any(k.startswith("handshake: ") for k in refused), refused
    assert refused.get("denied agent-r2-left put robot/r2-right/activity", 0) > 0, refused
    assert refused.get("denied agent-r2-left put host/hostC/ctl", 0) > 0, refused
    # the stolen certificate without its password: refused at the login, and counted
    assert refused.get("login agent-r2-left: no password", 0) > 0, refused


@pytest.mark.exclusive
def test_peer_to_peer_a_link_down_stalls_no_one_on_the_worlds_host(
    hosts: Hosts, tmp_path: Path
) -> None:
    """The stall first seen across machines, peer to peer (no router): world, recorder and
    r2-left on hostA, r2-right on hostB, every process a peer listening on all its
    interfaces. With hostB's link down for 10 s, r2-left (on the world's host) goes on
    commanding: the frames to r2-right are dropped when its link's queue is full instead of
    holding the world (the congestion control of each key, see BusConfig.congestion). The
    stall this guards against was 8.2 s long. And it goes on receiving: in 3 runs of 20,
    r2-left heard nothing for 8.3 to 8.4 wall s (the links to r2-right closing on every
    thread of Zenoh's receiving pool, see zenoh_bus.ZENOH_RUNTIME), then worked through the
    frames it had missed, so only the wall-clock silence shows it."""
    fleet = "acrossP"
    any_if = ["--listen", "tcp/0.0.0.0:0"]
    on_a = ["--fleet", fleet, "--connect", f"tcp/127.0.0.1:{PORT}", *any_if]
    hosts.run(
        "A",
        ["record", "--out", str(tmp_path), "--fleet", fleet, "--listen", f"tcp/0.0.0.0:{PORT}"],
        tmp_path / "recorder.log",
    )
    hosts.run("A", ["agent", "box_pushing", "--robot", "r2-left", *on_a], tmp_path / "r2-left.log")
    via = ["--fleet", fleet, "--connect", f"tcp/10.{hosts.net}.1.1:{PORT}", *any_if]
    hosts.run("B", ["agent", "box_pushing", "--robot", "r2-right", *via], tmp_path / "r2-right.log")
    world = hosts.run(
        "A",
        ["world", "box_pushing", *on_a, "--time-scale", "1", "--duration", "22"],
        tmp_path / "world.log",
    )
    log = tmp_path / "r2-right.log"
    _wait_for_frames(log)
    hosts.outage(1, after=5.0, length=10.0)
    world.wait(timeout=120)
    recorder = hosts.procs[0]
    os.killpg(recorder.pid, signal.SIGTERM)
    recorder.wait(timeout=30)
    rec = Record(tmp_path, fleet)
    left = _commands(rec, "r2-left")
    assert len(left) > 100, (tmp_path / "world.log").read_text()[-2000:]
    worst = max(b - a for a, b in itertools.pairwise(left))
    print(f"peer to peer: r2-left's longest gap between two commands: {worst:.2f} sim s")
    assert worst < 1.0, f"r2-left stopped commanding for {worst:.2f} sim s"
    silent, at = _longest_silence(rec, "r2-left")
    print(f"peer to peer: r2-left's longest silence: {silent:.2f} wall s (after sim {at:.2f} s)")
    assert silent < 3.0, f"r2-left went silent for {silent:.2f} wall s after sim {at:.2f} s"
