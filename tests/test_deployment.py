"""Deployments: the file and its checks, what differs from host to host, and a fleet of
three host daemons on this machine (real processes, real Zenoh) that ``alliance up
DEPLOYMENT`` runs, ``alliance chaos --attach`` faults through the daemons, and ``alliance
down`` stops, daemons and all. The same across network namespaces is in
test_across_hosts.py."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from alliance_app.deployed import DeployedProcesses
from alliance_app.down import ours
from alliance_app.host import HostDaemon
from alliance_app.report_text import rejections
from alliance_net.bus.config import free_tcp_endpoint
from alliance_net.deployment import load_deployment
from alliance_net.errors import ConfigError
from alliance_net.messages import Activity, ActuatorCommand, MotivationTrace, WorldTruth
from alliance_net.record import Record
from alliance_net.waiting import wait_until
from tests.fleet_helpers import fleet_name

APP = [sys.executable, "-m", "alliance_app"]
ROBOTS = ["r2-left", "r2-right", "genghis"]
STARTING = ["r2-left", "r2-right"]


def deployment_text(fleet: str, port: int, out: Path, **extra: str) -> str:
    head = "".join(f"{k} = {v}\n" for k, v in extra.items())
    return (
        f'fleet = "{fleet}"\nmission = "box_pushing"\nout = "{out}"\n{head}'
        f'[router]\nhost = "hostA"\nlisten = "tcp/127.0.0.1:{port}"\n'
        '[[hosts]]\nname = "hostA"\naddress = "127.0.0.1"\nruns = ["world", "recorder"]\n'
        '[[hosts]]\nname = "hostB"\nrobots = ["r2-left"]\n'
        '[[hosts]]\nname = "hostC"\nrobots = ["r2-right"]\n'
    )


def write(tmp: Path, text: str) -> Path:
    path = tmp / "deploy.toml"
    path.write_text(text)
    return path


# -- the file ------------------------------------------------------------------------


def test_a_deployment_says_where_each_process_runs_and_how_it_reaches_the_router(
    tmp_path: Path,
) -> None:
    text = deployment_text("lab", 7447, tmp_path / "runs").replace(
        'name = "hostC"\n', 'name = "hostC"\nconnect = "tcp/10.9.2.1:7447"\n'
    )
    text = text.replace('address = "127.0.0.1"', 'address = "10.9.1.1"')
    d = load_deployment(write(tmp_path, text), ROBOTS, STARTING)
    assert d.hosts == ["hostA", "hostB", "hostC"]
    assert d.host_of("world", "world") == "hostA" == d.host_of("router", "router")
    assert d.host_of("agent", "r2-right") == "hostC"
    assert d.connect("hostA") == "tcp/127.0.0.1:7447"  # the router's own host: loopback
    assert d.connect("hostB") == "tcp/10.9.1.1:7447"  # by the router host's address
    assert d.connect("hostC") == "tcp/10.9.2.1:7447"  # as the host says
    assert d.keys() is None and d.knowledge() == tmp_path / "runs" / "knowledge"
    with pytest.raises(ValueError, match="no host runs agent 'genghis'"):
        d.host_of("agent", "genghis")  # a spare left out: it cannot be added


BAD = [
    ("hostA", "hostZ", "router.host: one of the hosts (hostA, hostB, hostC)", 1),
    ('runs = ["world", "recorder"]', 'runs = ["recorder"]', "'world' on exactly one host", 1),
    ('robots = ["r2-left"]', 'robots = ["r2-left", "r2-right"]', "r2-right' on one host only", 1),
    ('robots = ["r2-left"]', 'robots = ["r2-lefty"]', "a robot of the mission", 1),
    ('robots = ["r2-left"]', "robots = []", "not placed: ['r2-left']", 1),
    ("tcp/127.0.0.1:", "tcpx/127.0.0.1:", "router.listen: listen 'tcpx/", 1),
    ('address = "127.0.0.1"\n', "", "hosts[0].address: the router host's address", 1),
    ('name = "hostB"', 'name = "hostA"', "hosts[1].name: a name no other host has", 1),
    ('name = "hostB"', 'name = "host B"', "hosts[1].name: Expected `str` matching", 1),
]


@pytest.mark.parametrize(("old", "new", "message", "count"), BAD)
def test_a_bad_deployment_names_the_file_the_field_and_what_was_expected(
    tmp_path: Path, old: str, new: str, message: str, count: int
) -> None:
    text = deployment_text("lab", 7447, tmp_path).replace(old, new, count)
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_deployment(path, ROBOTS, STARTING)
    assert str(err.value).startswith(f"{path}: "), err.value
    assert message in str(err.value), err.value


def test_a_secure_deployment_needs_its_credentials_folder(tmp_path: Path) -> None:
    path = write(tmp_path, deployment_text("lab", 7447, tmp_path, secure="true"))
    with pytest.raises(ConfigError, match="keys: the credentials folder"):
        load_deployment(path, ROBOTS, STARTING)


def test_what_differs_between_hosts_travels_as_words_each_daemon_fills_in(
    tmp_path: Path,
) -> None:
    path = write(tmp_path, deployment_text("lab", 7447, tmp_path / "base"))
    d = load_deployment(path, ROBOTS, STARTING)
    run = tmp_path / "base" / "run-7"
    launcher = DeployedProcesses(d, run, "hostA", run / "knowledge", write=False)
    argv = ["agent", "box_pushing", "--connect", "tcp/127.0.0.1:7447", "--knowledge"]
    sent = launcher.portable([*argv, str(run / "knowledge"), "--out", str(run)])
    assert sent[2:] == [
        "--connect",
        "@connect",
        "--knowledge",
        "@out/run-7/knowledge",
        "--out",
        "@out/run-7",
    ]
    kept = DeployedProcesses(d, run, "hostA", None, write=False).portable([*argv, "knowledge"])
    assert kept[-1] == "@knowledge"
    daemon = HostDaemon(d, "hostB", APP, out=tmp_path / "elsewhere")
    assert daemon.localize(sent)[2:] == [
        "--connect",
        "tcp/127.0.0.1:7447",
        "--knowledge",
        str(tmp_path / "elsewhere" / "run-7" / "knowledge"),
        "--out",
        str(tmp_path / "elsewhere" / "run-7"),
    ]


def test_a_daemon_starts_only_what_the_deployment_puts_on_its_host(tmp_path: Path) -> None:
    from alliance_net.messages import ProcessControl

    d = load_deployment(write(tmp_path, deployment_text("lab", 7447, tmp_path)), ROBOTS)
    daemon = HostDaemon(d, "hostB", APP, out=tmp_path)
    with pytest.raises(ValueError, match="agent r2-right runs on hostC, not on hostB"):
        daemon.handle(ProcessControl(request="start", role="agent", id="r2-right"))
    with pytest.raises(ValueError, match="world world runs on hostA"):
        daemon.handle(ProcessControl(request="start", role="world", id="world"))
    # and only the command line of the role it names: never anything else of the CLI
    for args, why in (
        (("keys", "init", "/tmp/x", "--robots", "r2-left"), "must run 'agent'"),
        (("agent", "box_pushing", "--robot", "r2-right"), "must give --robot r2-left once"),
        (("agent", "box_pushing"), "must give --robot r2-left once"),
        (("agent", "x", "--robot", "r2-left", "--knowledge", "/etc"), "--knowledge is this"),
        (("agent", "x", "--robot", "r2-left", "--connect=tcp/1.2.3.4:1"), "--connect is this"),
        (("agent", "x", "--robot", "r2-left", "--knowledge", "@out/../../x"), "inside this"),
    ):
        req = ProcessControl(request="start", role="agent", id="r2-left", args=args)
        with pytest.raises(ValueError, match=why):
            daemon.handle(req)
    assert daemon.processes.children == []


# -- a fleet of three daemons on this machine ------------------------------------------


class Daemons:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.fleet = fleet_name("deploy")
        port = int(free_tcp_endpoint().rsplit(":", 1)[1])
        self.path = write(tmp, deployment_text(self.fleet, port, tmp / "runs"))
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self) -> None:
        for h in ("hostA", "hostB", "hostC"):
            log = open(self.tmp / f"{h}.log", "ab")  # noqa: SIM115 - the daemon writes it
            self.procs[h] = subprocess.Popen(
                [*APP, "host", str(self.path), "--name", h],
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
            log.close()

    def log(self, host: str) -> str:
        return (self.tmp / f"{host}.log").read_text(errors="replace")

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)


@pytest.fixture
def daemons(tmp_path: Path) -> Iterator[Daemons]:
    d = Daemons(tmp_path)
    d.start()
    try:
        yield d
    finally:
        d.stop()


def run_cli(*args: str, timeout: float = 600.0) -> tuple[int, str]:
    p = subprocess.run(
        [*APP, *args], capture_output=True, text=True, timeout=timeout, start_new_session=True
    )
    return p.returncode, p.stdout + p.stderr


def fleet_running(run: Path) -> bool:
    path = run / "fleet.json"
    return path.is_file() and '"state": "running"' in path.read_text()


def every_agent_recorded(rec: Record, robots: list[str]) -> list[str]:
    """The robots whose activity, traces or commands are missing from the record."""
    missing = []
    for robot in robots:
        acts = [m for _e, m in rec.messages(Activity) if getattr(m, "robot", "") == robot]
        traces = [m for _e, m in rec.messages(MotivationTrace) if getattr(m, "robot", "") == robot]
        cmds = [m for _e, m in rec.messages(ActuatorCommand) if getattr(m, "robot", "") == robot]
        if not (acts and traces and cmds):
            missing.append(robot)
    return missing


@pytest.mark.slow
def test_up_through_three_host_daemons_then_attach_then_down(
    daemons: Daemons, tmp_path: Path
) -> None:
    # lockstep, to the end of the mission
    code, text = run_cli(
        "up", str(daemons.path), "--time-scale", "0", "--duration", "300", "--run", "lockstep"
    )
    assert code == 0, text + daemons.log("hostA")
    run = tmp_path / "runs" / "lockstep"
    rec = Record(run)
    truths = [m for _e, m in rec.messages(WorldTruth) if isinstance(m, WorldTruth)]
    assert truths and truths[-1].complete
    assert every_agent_recorded(rec, STARTING) == []
    fleet = json.loads((run / "fleet.json").read_text())
    assert fleet["state"] == "stopped"
    assert {(p["role"], p["id"], p["host"]) for p in fleet["processes"]} == {
        ("recorder", "recorder", "hostA"),
        ("world", "world", "hostA"),
        ("agent", "r2-left", "hostB"),
        ("agent", "r2-right", "hostC"),
    }
    assert (run / "logs" / "agent-r2-left.log").is_file()  # the run's logs, on its host

    # a shipped scenario in lockstep through the daemons decides as on one machine
    code, text = run_cli("chaos", "box_seize", "--deployment", str(daemons.path), "--run", "s")
    assert code == 0, text
    code, local = run_cli("chaos", "box_seize", "--out", str(tmp_path / "local"))
    assert code == 0, local
    digests = [
        json.loads((d / "verdict.json").read_text())["digest"]["sha256"]
        for d in (tmp_path / "runs" / "s", tmp_path / "local")
    ]
    assert digests[0] == digests[1]

    # real time, a seize and a restart by an attached controller, through hostC's daemon
    up = subprocess.Popen(
        [*APP, "up", str(daemons.path), "--time-scale", "2", "--run", "live"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    live = tmp_path / "runs" / "live"
    try:
        assert wait_until(lambda: fleet_running(live), 120.0, interval=0.2)
        scenario = tmp_path / "seize.toml"
        scenario.write_text(
            'name = "seize-through-daemons"\nmission = "box_pushing"\nduration = 45.0\n'
            '[[faults]]\nid = "seize-right"\nkind = "seize"\nrobot = "r2-right"\nat = 15.0\n'
            '[[faults]]\nid = "back"\nkind = "restart"\nrobot = "r2-right"\nat = 30.0\n'
            '[[expect]]\nkind = "takeover"\nname = "the survivor takes the right end"\n'
            'after = "seize-right"\ntask = "push-right"\nrobot = "r2-left"\nwithin = 12.0\n'
        )
        code, text = run_cli("chaos", str(scenario), "--attach", str(live))
        assert code == 0, text
        done = json.loads((live / "chaos.json").read_text())["faults"]
        assert [(f["kind"], f["robot"], f["host"]) for f in done] == [
            ("seize", "r2-right", "hostC"),
            ("restart", "r2-right", "hostC"),
        ]
        assert "SIGKILL to agent r2-right" in daemons.log("hostC")
        # lockstep up, box_seize, live up, the restart
        assert daemons.log("hostC").count("started agent r2-right") == 4
        code, text = run_cli("down", str(live))
        assert code == 0, text
        assert "none left" in text
        up.wait(60)
    finally:
        if up.poll() is None:
            os.killpg(up.pid, signal.SIGTERM)
            up.wait(60)
    # every daemon exited, and nothing any of them started runs
    assert all(p.wait(30) is not None for p in daemons.procs.values())
    pids = [
        p["pid"]
        for h in ("hostA", "hostB", "hostC")
        for p in json.loads((tmp_path / "runs" / f"host-{h}.json").read_text())["processes"]
    ]
    assert pids and not any(ours(p) for p in pids)


@pytest.mark.slow
def test_a_secured_deployment_runs_as_an_open_one_and_takes_nothing_from_a_rogue(
    tmp_path: Path,
) -> None:
    """``secure = true``: every daemon, the router and every process under mutual TLS with
    the credentials of ``alliance keys init --deployment``. The mission's decisions are
    those of the same deployment open (one digest); a rogue holding r2-right's valid
    certificate and password can neither speak for r2-left, pause the world, nor have a daemon kill an
    agent (``host/*/ctl`` is the launcher's and the chaos role's only)."""
    from alliance_net.codec import encode
    from alliance_net.keys import Keys
    from alliance_net.messages import Clock, ProcessControl, WorldControl
    from tests.rogue_client import session

    digests = {}
    for secure in (False, True):
        (tmp_path / ("secure" if secure else "open")).mkdir()
        d = Daemons(tmp_path / ("secure" if secure else "open"))
        keys = d.tmp / "keys"
        if secure:
            d.path.write_text(
                d.path.read_text().replace('out = "', f'secure = true\nkeys = "{keys}"\nout = "', 1)
            )
            code, text = run_cli("keys", "init", str(keys), "--deployment", str(d.path))
            assert code == 0 and "host-hostB" in os.listdir(keys)[0] + " ".join(os.listdir(keys)), (
                text
            )
        d.start()
        try:
            code, text = run_cli(
                "up", str(d.path), "--time-scale", "0", "--duration", "300", "--run", "l"
            )
            assert code == 0, text
            assert ("secured: mutual TLS" in text) == secure, text
            digests[secure] = json.loads((d.tmp / "runs" / "l" / "verdict.json").read_text())[
                "digest"
            ]["sha256"]
            if not secure:
                continue
            up = subprocess.Popen(
                [*APP, "up", str(d.path), "--time-scale", "1", "--duration", "12", "--run", "rt"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            run = d.tmp / "runs" / "rt"
            assert wait_until(functools.partial(fleet_running, run), 120.0, interval=0.2)
            info = json.loads((run / "fleet.json").read_text())
            endpoint = "tls/" + info["connect"][0].split("/", 1)[1]
            rogue = session(
                endpoint,
                str(keys / "ca.pem"),
                str(keys / "agent-r2-right.pem"),
                str(keys / "agent-r2-right.key"),
                "agent-r2-right",
                (keys / "agent-r2-right.password").read_text().strip(),
            )
            fk = Keys(d.fleet)
            kill = ProcessControl(
                request="signal", role="agent", id="r2-left", signal="SIGKILL", seq=1
            )
            for _ in range(10):
                rogue.put(fk.host_ctl("hostB"), encode(kill))
                rogue.put(fk.world_control, encode(WorldControl(paused=True)))
            assert up.wait(120) in (0, 1)  # ran to its duration, mission complete or not
            rogue.close()  # type: ignore[no-untyped-call]
            rec = Record(run)
            clocks = [m.sim_time for _e, m in rec.messages(Clock) if isinstance(m, Clock)]
            assert clocks and max(clocks) >= 11.0  # never paused
            refused = rejections(rec)  # counted by the router, recorded, in the summary
            assert refused.get("denied agent-r2-right put world/control", 0) >= 10, refused
            assert refused.get("denied agent-r2-right put host/hostB/ctl", 0) >= 10, refused
            assert "the router refused" in (run / "summary.txt").read_text()
            assert "SIGKILL" not in d.log("hostB"), d.log("hostB")
            left = [p for p in info["processes"] if p["id"] == "r2-left"]
            assert left and json.loads((d.tmp / "runs" / "host-hostB.json").read_text())[
                "processes"
            ][-1]["exit"] in (0, -15)  # stopped at the end, not killed
        finally:
            run_cli("down", str(d.tmp / "runs" / "l"))
            d.stop()
    assert digests[True] == digests[False]


def test_the_example_deployment_of_the_readme_loads() -> None:
    path = Path(__file__).parent.parent / "docs" / "lab-deployment.toml"
    d = load_deployment(path, ROBOTS, STARTING)
    assert d.connect("hostC") == "tcp/10.0.0.1:7447"
    assert d.host_of("agent", "genghis") == "hostC"
