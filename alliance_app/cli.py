"""The ``alliance`` command line."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import typer

# what a plug-in written against an older API should change: shown once per place
warnings.filterwarnings("default", category=DeprecationWarning, module=r"robot_agent\.")

if TYPE_CHECKING:
    import threading

    import zenoh

    from alliance_net.bus.config import BusConfig
    from alliance_net.bus.rejections import LogTap
    from alliance_net.bus.zenoh_bus import ZenohBus
    from alliance_net.deployment import Deployment
    from alliance_net.keys import Keys
    from alliance_net.mission import Mission

app = typer.Typer(
    help="ALLIANCE / L-ALLIANCE fault-tolerant multi-robot teams over Eclipse Zenoh.",
    no_args_is_help=True,
    add_completion=False,
)
bench_app = typer.Typer(help="Benchmarks that print figures.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


MODE_HELP = (
    "peer (the default: peers connect to each other) or client (every message through the"
    " router of --connect: alliance router)"
)


KEYS_HELP = "the fleet's credentials folder (alliance keys init): every link mutual TLS"
ALLOCATOR_HELP = (
    "who decides which behavior set a robot runs: alliance (the default), or a baseline to"
    " compare against: auction (MURDOCH-style), central (one dispatcher process)"
)
RESTART_CRASHED = (
    "start an agent that crashes again (default: it stays down and the run ends in an error)"
)
OR_FREE_HELP = "listen on a free port instead when the --listen one is taken (else: an error)"


def _bus_config(
    listen: list[str],
    connect: list[str],
    lease_ms: int,
    faults: bool = True,
    mode: str = "peer",
    keys: Path | None = None,
    name: str = "",
    or_free_port: bool = False,
) -> BusConfig:
    config = _plain_config(listen, connect, lease_ms, faults, mode)
    if or_free_port:
        import msgspec

        config = msgspec.structs.replace(config, listen_or_free=True)
    if keys is None:
        return config
    from alliance_net.bus.config import with_keys

    try:
        return with_keys(config, str(keys), name)
    except ValueError as exc:
        _fail(exc)
        raise  # (unreachable: _fail exits)


def _plain_config(
    listen: list[str], connect: list[str], lease_ms: int, faults: bool, mode: str
) -> BusConfig:
    from alliance_net.bus.config import BusConfig, check_endpoint, default_listen

    try:
        for e in listen:
            check_endpoint(e, "--listen")
        for e in connect:
            check_endpoint(e, "--connect")
        if mode not in ("peer", "client"):
            raise ValueError(f"--mode {mode!r}: expected peer or client")
        if mode == "client" and not connect:
            raise ValueError("--mode client: needs --connect, the router's endpoint")
    except ValueError as exc:
        _fail(exc)
    if mode == "client":
        # a client listens nowhere: everything goes through its router
        return BusConfig(
            mode="client", listen=(), connect=tuple(connect), lease_ms=lease_ms, faults=faults
        )
    return BusConfig(
        listen=tuple(listen) or (default_listen(connect),),
        connect=tuple(connect),
        lease_ms=lease_ms,
        faults=faults,
    )


def _open_bus(fleet: str, role: str, member: str, config: BusConfig) -> ZenohBus:
    """The process's Zenoh bus, or a one-line error; with ``--connect``, a warning while
    none of the endpoints can be reached (Zenoh keeps trying)."""
    from alliance_net.bus.base import Member
    from alliance_net.bus.zenoh_bus import BusOpenError, ZenohBus
    from alliance_net.keys import Keys

    if config.mode == "client":
        return _open_client(fleet, role, member, config)
    try:
        bus = ZenohBus(Keys(fleet), Member(role, member), config)
    except (BusOpenError, ValueError) as exc:
        _fail(exc)
    if config.connect:
        bus.warn_until_connected()
    return bus


def _open_client(fleet: str, role: str, member: str, config: BusConfig) -> ZenohBus:
    """A client session: Zenoh refuses to open one while no router can be reached, so try
    again every second, saying so after 3 s and every 10 s, until a router answers or the
    process is told to stop."""
    import logging
    import signal

    from alliance_net.bus.base import Member
    from alliance_net.bus.zenoh_bus import BusOpenError, open_when_reachable
    from alliance_net.keys import Keys

    log = logging.getLogger("alliance.bus")
    stop: list[int] = []
    previous = {s: signal.signal(s, lambda n, _f: stop.append(n)) for s in (2, 15)}
    next_warning = [3.0]

    def go_on(waited: float) -> bool:
        if waited >= next_warning[0]:
            log.warning(
                "cannot reach the router at %s after %.0f s; still trying",
                ", ".join(config.connect),
                waited,
            )
            next_warning[0] = waited + 10.0
        return not stop

    try:
        return open_when_reachable(Keys(fleet), Member(role, member), config, go_on)
    except ValueError as exc:
        _fail(exc)
    except BusOpenError as exc:
        if stop:
            raise typer.Exit(1) from None
        _fail(exc)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    raise AssertionError("unreachable")  # (_fail exits)


@app.command()
def world(
    world_file: str = typer.Argument(..., help="a world file, or the name of a shipped world"),
    fleet: str = typer.Option("default", help="fleet name (the key prefix is alliance/<fleet>)"),
    listen: list[str] = typer.Option([], help="Zenoh endpoint to listen on (repeatable)"),
    connect: list[str] = typer.Option([], help="Zenoh endpoint to connect to (repeatable)"),
    or_free_port: bool = typer.Option(False, "--or-free-port", help=OR_FREE_HELP),
    lease_ms: int = typer.Option(1000, help="Zenoh lease: how soon a frozen peer is noticed"),
    mode: str = typer.Option("peer", help=MODE_HELP),
    keys: Path | None = typer.Option(None, help=KEYS_HELP),
    time_scale: float = typer.Option(1.0, help="sim seconds per wall second; 0: lockstep"),
    seed: int | None = typer.Option(None, help="noise seed (default: the world file's)"),
    duration: float | None = typer.Option(None, help="stop after this many sim seconds"),
    stop_when_complete: bool = typer.Option(
        False, help="stop once the mission is complete (else at --duration, or when stopped)"
    ),
    start_timeout: float = typer.Option(
        10.0, help="wall seconds to wait for every robot's agent to answer before time starts"
    ),
    hold: bool = typer.Option(
        False, help="lockstep: hold at sim 0 until a controller sets a hold time (world/control)"
    ),
    dispatcher: bool = typer.Option(
        False, help="lockstep: a central dispatcher takes part (the central allocator baseline)"
    ),
) -> None:
    """Run the world server process of a fleet."""
    import logging

    from alliance_net.errors import ConfigError
    from alliance_net.worlds.spec import find_world
    from world_server.server import WorldServer

    logging.basicConfig(level=logging.INFO, format="%(asctime)s world %(message)s")
    try:
        spec = find_world(world_file)
    except ConfigError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    config = _bus_config(
        listen, connect, lease_ms, mode=mode, keys=keys, name="world", or_free_port=or_free_port
    )
    bus = _open_bus(fleet, "world", "world", config)
    try:
        server = WorldServer(
            spec,
            bus,
            time_scale=time_scale,
            seed=seed,
            start_timeout=start_timeout,
            hold_at=0.0 if hold else None,
            dispatcher=dispatcher,
        )
        server.install_signal_handlers()
        server.run(duration, stop_when_complete)
    finally:
        bus.close()


def _fail(exc: Exception) -> NoReturn:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(2)


@app.command()
def agent(
    mission: str = typer.Argument(..., help="a mission file, or an installed mission's name"),
    robot: str = typer.Option(..., help="this agent's robot id"),
    fleet: str = typer.Option("default", help="fleet name"),
    listen: list[str] = typer.Option([], help="Zenoh endpoint to listen on (repeatable)"),
    connect: list[str] = typer.Option([], help="Zenoh endpoint to connect to (repeatable)"),
    or_free_port: bool = typer.Option(False, "--or-free-port", help=OR_FREE_HELP),
    lease_ms: int = typer.Option(1000, help="Zenoh lease (ms)"),
    mode: str = typer.Option("peer", help=MODE_HELP),
    keys: Path | None = typer.Option(None, help=KEYS_HELP),
    knowledge: Path | None = typer.Option(None, help="directory of learned L-ALLIANCE knowledge"),
    seed: int = typer.Option(0, help="the run's seed (each behavior set draws its own stream)"),
    exit_without_world: float = typer.Option(
        60.0,
        help="stop when the world has been off the bus this many wall seconds (0: never)",
    ),
    formulas: str = typer.Option(
        "mission", help="L-ALLIANCE's δ_fast formulas: mission (as its file says), paper, strict"
    ),
    world: str = typer.Option(
        "", help="a world (name or file) instead of the mission's own, as the world runs it"
    ),
    allocator: str = typer.Option("alliance", help=ALLOCATOR_HELP),
) -> None:
    """Run one robot's agent process."""
    import logging

    from alliance_net.errors import ConfigError
    from robot_agent.agent import Agent
    from robot_agent.mission import load_mission

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s agent {robot} %(message)s")
    try:
        m = load_mission(mission, world or None).with_formulas(formulas)
        m.robot_params(robot)
    except (ConfigError, ValueError) as exc:
        _fail(exc)
    config = _bus_config(
        listen,
        connect,
        lease_ms,
        mode=mode,
        keys=keys,
        name=f"agent-{robot}",
        or_free_port=or_free_port,
    )
    bus = _open_bus(fleet, "agent", robot, config)
    try:
        a = Agent(
            m,
            robot,
            bus,
            knowledge,
            seed=seed,
            exit_without_world=exit_without_world,
            allocator=allocator,
        )
        a.install_signal_handlers()
        a.run()
    except Exception:
        # a bug in a behavior (or in the agent): the traceback, plain, as the last lines of
        # the log, where the launcher reads it for its crash report
        import traceback

        sys.stdout.flush()
        traceback.print_exc()
        sys.stderr.flush()
        from alliance_app.up import EXIT_CRASHED

        raise SystemExit(EXIT_CRASHED) from None
    finally:
        bus.close()


@app.command()
def router(
    listen: list[str] = typer.Option(
        [], help="endpoint to listen on (repeatable; default tcp/0.0.0.0:7447: every interface)"
    ),
    lease_ms: int = typer.Option(1000, help="Zenoh lease (ms)"),
    keys: Path | None = typer.Option(None, help=KEYS_HELP),
    fleet: str | None = typer.Option(
        None,
        help="the fleet whose router this is: with --keys, what it refuses (failed handshakes,"
        " denied messages) is counted and published on stats/router/router",
    ),
) -> None:
    """Run a Zenoh router for fleets whose processes are its clients (--mode client), on
    this machine or across machines: only the router's endpoint need be reachable."""
    import logging
    import os
    import signal
    import threading

    import zenoh

    from alliance_net.bus.config import BusConfig, check_endpoint, with_keys
    from alliance_net.bus.rejections import ZENOH_LOG, LogTap
    from alliance_net.bus.zenoh_bus import BusOpenError, open_session
    from alliance_net.keys import Keys

    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(message)s")
    log = logging.getLogger("alliance.router")
    tap = None
    try:
        for e in listen:
            check_endpoint(e, "--listen")
        fleet_keys = Keys(fleet) if fleet else None
        config = BusConfig(
            mode="router", listen=tuple(listen) or ("tcp/0.0.0.0:7447",), lease_ms=lease_ms
        )
        if keys is not None:
            config = with_keys(config, str(keys), "router")
            if fleet_keys is not None:
                tap = LogTap(fleet_keys.prefix)
                tap.start()
                os.environ.setdefault("RUST_LOG", ZENOH_LOG)
                zenoh.init_log_from_env_or("warn")
        session = open_session(config)
    except (ValueError, BusOpenError) as exc:
        _fail(exc)
    done = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda _n, _f: done.set())
    log.info("router listening on %s (%s)", ", ".join(config.listen), session.info.zid())

    if tap is None or fleet_keys is None:
        try:
            while not done.wait(1.0):
                pass
        finally:
            session.close()  # type: ignore[no-untyped-call]
        return
    _count_refusals_per_run(session, tap, fleet_keys, done, log)


def _count_refusals_per_run(
    session: zenoh.Session, tap: LogTap, fleet_keys: Keys, done: threading.Event, log: Any
) -> None:
    """Publish what the router refused during each run (from the launcher's liveliness
    token appearing to its going): at the run's start (zeros), every second, at once on a
    change and whenever a member leaves (so the recorder, which stops after the agents and
    the world, still records the last count), and at its end. What was refused before a
    run, or between runs, is logged, never counted in a run."""
    import threading

    import zenoh

    from alliance_net.bus.rejections import since
    from alliance_net.codec import encode
    from alliance_net.messages import BusStats

    lock = threading.Lock()
    run: dict[str, Any] = {"on": False, "base": {}}
    wake = threading.Event()

    def publish(final: bool) -> None:
        with lock:
            if not run["on"] and not final:
                return
            counts = since(tap.snapshot(), run["base"])
        msg = BusStats(
            role="router",
            id="router",
            counters={"rejected": sum(counts.values())},
            rejected=counts,
            final=final,
        )
        session.put(fleet_keys.stats("router", "router"), encode(msg))

    def on_launcher(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            with lock:
                run["on"], run["base"] = True, tap.snapshot()
            log.info("a run began: refusals counted from zero")
            publish(False)
        else:
            publish(True)
            with lock:
                run["on"] = False
            log.info("the run ended")

    def on_member(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            wake.set()

    live = session.liveliness()
    subs = [
        live.declare_subscriber(fleet_keys.key("alive/launcher/**"), on_launcher, history=True),
        live.declare_subscriber(fleet_keys.all_alive, on_member),
    ]
    try:
        last: dict[str, int] = {}
        while not done.is_set():
            wake.wait(1.0)
            wake.clear()
            now = tap.snapshot()
            if now != last:
                log.warning("refused since the router started: %s", now)
                last = now
            publish(False)
        publish(True)
    finally:
        for sub in subs:
            sub.undeclare()  # type: ignore[no-untyped-call]
        session.close()  # type: ignore[no-untyped-call]


def _is_deployment(arg: str) -> bool:
    """Whether ``arg`` names a deployment file (a TOML file with ``[[hosts]]``)."""
    import tomllib

    p = Path(arg)
    if p.suffix != ".toml" or not p.is_file():
        return False
    try:
        return "hosts" in tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError):
        return False


BUNDLE_HELP = (
    "with a deployment: this host's credentials folder (its bundle: alliance keys bundle),"
    " instead of the deployment's keys"
)


def _load_deployment(path: Path, keys: Path | None = None) -> tuple[Deployment, Mission]:
    """A deployment file checked against its mission's robots, and the mission; ``keys``
    replaces its credentials folder (a host's bundle where the file names another)."""
    from alliance_net.deployment import load_deployment
    from robot_agent.mission import load_mission

    d = load_deployment(path)
    if keys is not None:
        d = d.with_keys(keys)
    mission = load_mission(d.spec.mission, d.spec.world or None)
    return d.check_robots(mission.robots, mission.starting_robots), mission


@app.command()
def host(
    deployment: Path = typer.Argument(..., help="the fleet's deployment file (TOML)"),
    name: str = typer.Option(..., help="which of the deployment's hosts this machine is"),
    out: Path | None = typer.Option(
        None, help="this host's run directory (default: the deployment's out)"
    ),
    keys: Path | None = typer.Option(None, help=BUNDLE_HELP),
    systemd_unit: bool = typer.Option(
        False,
        "--systemd-unit",
        help="print a systemd unit that runs this daemon as a service, and exit",
    ),
) -> None:
    """Run the host daemon of one machine of a fleet across machines: it runs the router if
    the deployment puts it here, then starts, supervises and signals this host's processes
    as alliance up and alliance chaos --attach ask, until alliance down (or SIGTERM)."""
    import logging
    import sys

    from alliance_app.host import run_host
    from alliance_net.bus.credentials import member_name
    from alliance_net.errors import ConfigError

    try:
        d, _mission = _load_deployment(deployment, keys)
        d.host(name)
    except (ConfigError, ValueError) as exc:
        _fail(exc)
    if systemd_unit:
        from alliance_app.host import systemd_unit as unit

        typer.echo(unit(d, name, Path(sys.executable), out), nl=False)
        return
    logging.basicConfig(level=logging.INFO, format="%(asctime)s host %(message)s")
    keys = d.keys()

    def open_bus(connect: str) -> ZenohBus:
        config = _bus_config(
            [],
            [connect],
            d.spec.lease_ms,
            faults=False,
            mode="client",
            keys=keys,
            name=member_name("host", name),
        )
        return _open_bus(d.fleet, "host", name, config)

    try:
        run_host(d, name, [sys.executable, "-m", "alliance_app"], open_bus, out)
    except (RuntimeError, OSError) as exc:
        _fail(exc)


keys_app = typer.Typer(help="A fleet's credentials: certificate authority and certificates.")
app.add_typer(keys_app, name="keys")


@keys_app.command("init")
def keys_init(
    folder: Path | None = typer.Argument(
        None, help="where to write them (a new folder; default: the deployment's keys)"
    ),
    fleet: str = typer.Option("default", help="the fleet's name (in the authority's name)"),
    robots: str = typer.Option("", help="the robots' ids, comma-separated (spares too)"),
    hosts: str = typer.Option(
        "127.0.0.1",
        help="the addresses the members listen on, comma-separated (IPs or names); with"
        " --deployment, more addresses the router is reached by",
    ),
    deployment: Path | None = typer.Option(
        None,
        help="a deployment file: its fleet, its mission's robots, a certificate for each"
        " host daemon (host-<name>); only the router's certificate may serve, for the"
        " addresses by which the hosts reach it",
    ),
) -> None:
    """Make a fleet's certificate authority and a certificate, key and password for each
    member: world, recorder, launcher, router, chaos, agent-<robot> for each robot (and
    host-<name> for each host daemon of a deployment). For a deployment, give each host
    only its bundle (alliance keys bundle), never this folder: it holds the authority's
    key and every password."""
    import shlex

    from alliance_net.bus.credentials import make_fleet_keys
    from alliance_net.errors import ConfigError

    ids = [r.strip() for r in robots.split(",") if r.strip()]
    addresses = [h.strip() for h in hosts.split(",") if h.strip()]
    daemons: list[str] = []
    servers: dict[str, list[str]] | None = None
    if deployment is not None:
        try:
            d, m = _load_deployment(deployment)
        except (ConfigError, ValueError) as exc:
            _fail(exc)
        fleet, ids, daemons = d.fleet, ids or m.robots, d.hosts
        servers = {"router": ["localhost", *d.router_addresses(), *addresses]}
        if folder is None:
            if not d.spec.keys:
                _fail(ConfigError(str(deployment), "keys", "the credentials folder to make"))
            folder = Path(d.spec.keys)
    if folder is None:
        _fail(ValueError("FOLDER: expected where to write the credentials (or --deployment)"))
    if not ids:
        _fail(ValueError("--robots: expected robot ids, comma-separated (or --deployment)"))
    try:
        members = make_fleet_keys(folder, fleet, ids, addresses, daemons, servers)
    except (OSError, ValueError) as exc:
        _fail(exc)
    typer.echo(f"{folder}: a fleet authority and {len(members)} members' certificates")
    if deployment is not None:
        typer.echo(
            "give each host only its bundle, never this folder: alliance keys bundle"
            f" {shlex.quote(str(folder))} --deployment {shlex.quote(str(deployment))}"
            " --host H --out DIR"
        )


@keys_app.command("bundle")
def keys_bundle(
    folder: Path = typer.Argument(..., help="the credentials folder alliance keys init made"),
    deployment: Path = typer.Option(..., help="the deployment file the keys were made for"),
    host: str = typer.Option(..., help="the host the bundle is for"),
    out: Path = typer.Option(..., help="where to write the bundle (a new or empty folder)"),
) -> None:
    """Write what one host of a deployment needs and nothing more: the authority's
    certificate, the access control, and the certificate, key and password of its daemon
    and of each member it runs (the launcher's and the chaos controller's on the
    recorder's host; the router's and the fleet's users.txt on the router's). Never the
    authority's key. Copy it to the host as the deployment's keys folder."""
    from alliance_net.bus.credentials import bundle
    from alliance_net.errors import ConfigError

    try:
        d, _m = _load_deployment(deployment)
        members = d.members_of(host)
        files = bundle(folder, members, out, users=d.spec.router.host == host)
    except (ConfigError, ValueError, OSError) as exc:
        _fail(exc)
    typer.echo(f"{out}: {len(files)} files for {host} ({', '.join(members)})")
    typer.echo(
        f"copy it to {host}, where the deployment's keys ({d.spec.keys!r}) are, or give"
        f" {host}'s daemon --keys DIR"
    )


@keys_app.command("rotate")
def keys_rotate(
    folder: Path = typer.Argument(..., help="the credentials folder alliance keys init made"),
    member: str = typer.Argument(
        ..., help="the member: world, recorder, launcher, chaos, router, agent-<robot>, host-<h>"
    ),
) -> None:
    """A new certificate, key and password for one member; the old password is dropped
    from users.txt, so the old credentials are refused once the router's host daemon (or,
    on one machine, the fleet) is restarted with the new users.txt. Then make the bundles
    of the member's host and of the router's host again, and copy them."""
    from alliance_net.bus.credentials import rotate

    try:
        rotate(folder, member)
    except (OSError, ValueError) as exc:
        _fail(exc)
    typer.echo(
        f"{folder}: {member} has a new certificate, key and password; restart the router"
        " (its host daemon) so that users.txt drops the old password, and give the"
        f" member's host its new bundle"
    )


@app.command()
def down(
    directory: Path = typer.Argument(..., help="a running fleet's run directory (its fleet.json)"),
    grace: float = typer.Option(30.0, help="wall seconds to wait for the launcher to stop all"),
    keep_hosts: bool = typer.Option(
        False, help="a fleet across machines: leave the host daemons running for the next up"
    ),
) -> None:
    """Stop a fleet started by alliance up (or alliance chaos) on this machine: its launcher
    first, which stops its processes and writes the record out; then whatever of the
    fleet's processes is still there (a launcher killed by SIGKILL leaves none running, but
    a frozen one is thawed and stopped here). Acts only on the pids of the fleet.json, and
    only while each is still one of this project's processes. A fleet across machines
    (alliance up DEPLOYMENT) is stopped through its host daemons, on every host, and the
    daemons exit after (the router's last) unless --keep-hosts."""
    from alliance_app.down import stop_fleet

    try:
        stopped = stop_fleet(directory, grace, typer.echo, keep_hosts)
    except (OSError, ValueError) as exc:
        _fail(exc)
    typer.echo(f"fleet stopped: {stopped} processes ended, none left")


@app.command()
def dispatcher(
    mission: str = typer.Argument(..., help="a mission file, or an installed mission's name"),
    fleet: str = typer.Option("default", help="fleet name"),
    listen: list[str] = typer.Option([], help="Zenoh endpoint to listen on (repeatable)"),
    connect: list[str] = typer.Option([], help="Zenoh endpoint to connect to (repeatable)"),
    or_free_port: bool = typer.Option(False, "--or-free-port", help=OR_FREE_HELP),
    lease_ms: int = typer.Option(1000, help="Zenoh lease (ms)"),
    mode: str = typer.Option("peer", help=MODE_HELP),
    keys: Path | None = typer.Option(None, help=KEYS_HELP),
    exit_without_world: float = typer.Option(
        60.0,
        help="stop when the world has been off the bus this many wall seconds (0: never)",
    ),
) -> None:
    """Run the central dispatcher of a fleet (the ``central`` allocator baseline: never
    ALLIANCE's): it assigns the robots their tasks by solving the assignment problem."""
    import logging

    from alliance_net.dispatcher import DispatcherProcess
    from alliance_net.errors import ConfigError
    from alliance_net.mission import load_mission_file

    logging.basicConfig(level=logging.INFO, format="%(asctime)s dispatcher %(message)s")
    try:
        m = load_mission_file(mission)
    except (ConfigError, ValueError) as exc:
        _fail(exc)
    config = _bus_config(
        listen,
        connect,
        lease_ms,
        mode=mode,
        keys=keys,
        name="dispatcher",
        or_free_port=or_free_port,
    )
    bus = _open_bus(fleet, "dispatcher", "dispatcher", config)
    try:
        d = DispatcherProcess(bus, m.spec.allocation.central, exit_without_world)
        d.install_signal_handlers()
        d.run()
    finally:
        bus.close()


@app.command()
def record(
    out: Path = typer.Option(..., help="run directory to append the record to"),
    fleet: str = typer.Option("default", help="fleet name"),
    listen: list[str] = typer.Option([], help="Zenoh endpoint to listen on (repeatable)"),
    connect: list[str] = typer.Option([], help="Zenoh endpoint to connect to (repeatable)"),
    or_free_port: bool = typer.Option(False, "--or-free-port", help=OR_FREE_HELP),
    lease_ms: int = typer.Option(1000, help="Zenoh lease (ms)"),
    mode: str = typer.Option("peer", help=MODE_HELP),
    keys: Path | None = typer.Option(None, help=KEYS_HELP),
    exit_without_world: float = typer.Option(
        60.0,
        help="stop when the world has been off the bus this many wall seconds (0: never)",
    ),
) -> None:
    """Run the recorder process: everything on the fleet's key space, to OUT/record.bin."""
    import logging

    from alliance_net.recorder import Recorder

    logging.basicConfig(level=logging.INFO, format="%(asctime)s recorder %(message)s")
    config = _bus_config(
        listen,
        connect,
        lease_ms,
        faults=False,
        mode=mode,
        keys=keys,
        name="recorder",
        or_free_port=or_free_port,
    )
    bus = _open_bus(fleet, "recorder", "recorder", config)
    try:
        r = Recorder(bus, out, exit_without_world=exit_without_world)
        r.install_signal_handlers()
        r.run()
    finally:
        bus.close()


@app.command()
def up(
    mission: str | None = typer.Argument(
        None,
        help="a mission file, an installed mission's name (default: the default one), or a"
        " deployment file (a TOML file with hosts tables: a fleet across machines, through"
        " their alliance host)",
    ),
    fleet: str | None = typer.Option(None, help="fleet name (default: <mission>-<pid>)"),
    time_scale: float = typer.Option(1.0, help="sim seconds per wall second; 0: lockstep"),
    seed: int | None = typer.Option(None, help="world seed (default: the world file's)"),
    duration: float | None = typer.Option(None, help="stop after this many sim seconds"),
    out: Path | None = typer.Option(None, help="run directory (default: runs/<fleet>)"),
    knowledge: Path = typer.Option(Path("knowledge"), help="directory of learned knowledge"),
    kill: list[str] = typer.Option([], help="ROBOT@SIM_S: SIGKILL that agent then (repeatable)"),
    seize: list[str] = typer.Option(
        [], help="ROBOT@SIM_S: kill that agent and take its body out of the arena"
    ),
    restart: list[str] = typer.Option([], help="ROBOT@SIM_S: start that agent again then"),
    restart_crashed: bool = typer.Option(False, help=RESTART_CRASHED),
    expect_crashes: bool = typer.Option(
        False,
        "--expect-crashes",
        help="an agent that crashes (or is killed by hand) does not end the run: it is"
        " recorded, and the robot stays down",
    ),
    allocator: str = typer.Option("alliance", help=ALLOCATOR_HELP),
    view: bool = typer.Option(False, help="follow the run live in the browser"),
    router: bool | None = typer.Option(
        None,
        "--router/--peer",
        help="every process a client of a Zenoh router the launcher starts, or peers"
        " (default: a router in lockstep and for teams of more than 24, else peers)",
    ),
    secure: bool = typer.Option(
        False, help="mutual TLS on every link, with credentials made for the run (<out>/keys)"
    ),
    keys: Path | None = typer.Option(None, help=BUNDLE_HELP),
    run: str | None = typer.Option(
        None, help="with a deployment: the run's name under its out (default: date and time)"
    ),
    on_host: str | None = typer.Option(
        None, "--host", help="with a deployment: the host this is (default: the recorder's)"
    ),
    report: bool = typer.Option(
        True, help="draw the report's figures and page (later: alliance report RUN_DIR)"
    ),
) -> None:
    """Start a whole fleet, run the mission, stop everything, report: on this machine, or
    across machines through the host daemons of a deployment file.

    Exit status 0 exactly when the mission completed (and no agent crashed); 5 when an
    agent crashed."""
    from alliance_app import runs
    from alliance_app.up import FleetRun, Plan, parse_at, up_scenario
    from alliance_net.errors import ConfigError
    from alliance_net.missions import default_package, package_of
    from chaos.scenario import check_against
    from robot_agent.mission import load_mission

    try:
        if mission is None:
            mission = default_package().name
        deployment = None
        if _is_deployment(mission):
            if out is not None or router is not None or secure or fleet is not None:
                raise ValueError(
                    "--out, --fleet, --router and --secure: a deployment file says these"
                    " (out, fleet, its router, secure)"
                )
            deployment, m = _load_deployment(Path(mission), keys)
            mission = deployment.spec.mission
        else:
            m = load_mission(mission)
        if keys is not None and deployment is None:
            raise ValueError(
                "--keys: a host's credentials for a deployment (give a deployment file);"
                " on one machine --secure makes the run's own"
            )
        pkg = package_of(m.name)
        plan = Plan(
            mission=mission,
            deployment=deployment,
            host=on_host,
            run=run,
            world=deployment.spec.world or None if deployment is not None else None,
            seed_knowledge=pkg.knowledge_path() if pkg is not None else None,
            fleet=fleet,
            time_scale=time_scale,
            seed=seed,
            duration=duration,
            out=out,
            knowledge=knowledge,
            kill=parse_at(kill, "--kill"),
            seize=parse_at(seize, "--seize"),
            restart=parse_at(restart, "--restart"),
            restart_crashed=restart_crashed,
            expect_crashes=expect_crashes,
            allocator=allocator,
            router=router,
            secure=secure,
        )
        sc = up_scenario(plan, m)
        check_against(sc, m, "alliance up")
        fr = FleetRun(plan, m, typer.echo)
        verdict = runs.execute(sc, fr, typer.echo, m, show_verdict=False, view=view, report=report)
    except (ConfigError, ValueError, RuntimeError) as exc:
        _fail(exc)
    done = "complete" if verdict.completed else "not complete"
    typer.echo(f"mission {m.name}: {done}")
    if verdict.error and verdict.crashed:
        raise typer.Exit(verdict.exit_status)
    raise typer.Exit(0 if verdict.completed else 1)


@app.command()
def trials(
    mission: str = typer.Argument(..., help="an installed mission's name, or a mission file"),
    trials: int = typer.Option(8, "--trials", min=1, max=100, help="how many trials in a row"),
    scenario: str | None = typer.Option(
        None, help="run this scenario (its faults in every trial) instead of the plain mission"
    ),
    out: Path | None = typer.Option(
        None, help="directory of the trials (default: runs/trials-<mission>)"
    ),
    seed: int | None = typer.Option(None, help="the one seed of every trial"),
    formulas: str = typer.Option(
        "mission", help="L-ALLIANCE's δ_fast formulas: mission (as its file says), paper, strict"
    ),
    degrade: str | None = typer.Option(
        None, help="ROBOT:SENSOR@K: that sensor dead from trial K on (green:ir:side@3)"
    ),
    from_shipped: bool = typer.Option(
        False, help="start from the knowledge the mission ships (default: from none)"
    ),
) -> None:
    """Run trials of a mission in a row, the robots' learned knowledge carried from one to
    the next, and show what the team learned.

    Each trial runs in lockstep from the same world. Prints a table per trial, draws
    learning.png and trials.html, and ends with the line
    ``trial completion: first <s> s, last <s> s, optimal <s> s``. Exit status 0 when the
    last trial completed."""
    from alliance_app import trials as trials_mod
    from alliance_net.errors import ConfigError

    try:
        d = trials_mod.Degrade.parse(degrade) if degrade else None
        directory = out or Path("runs") / f"trials-{Path(mission).stem}"
        result = trials_mod.run(
            mission,
            trials,
            directory,
            typer.echo,
            scenario=scenario,
            seed=seed,
            formulas=formulas,
            degrade=d,
            from_shipped=from_shipped,
        )
    except (ConfigError, ValueError, RuntimeError) as exc:
        _fail(exc)
    raise typer.Exit(0 if result.trials and result.trials[-1].completed else 1)


@app.command()
def chaos(
    scenario: str | None = typer.Argument(
        None,
        help="a scenario file, or the name of one an installed mission ships "
        "(default: the default mission's main scenario)",
    ),
    out: Path | None = typer.Option(None, help="run directory (default: runs/<fleet>)"),
    attach: Path | None = typer.Option(
        None, help="a running fleet's run directory (from alliance up) to act on instead"
    ),
    list_: bool = typer.Option(False, "--list", help="list the shipped scenarios and exit"),
    seed: int | None = typer.Option(
        None, help="the run's one seed (default: the scenario's, else the world file's)"
    ),
    restart_recorder: bool = typer.Option(
        False, help="start the recorder again if it dies (else the run stops, exit status 4)"
    ),
    restart_crashed: bool = typer.Option(False, help=RESTART_CRASHED),
    allocator: str | None = typer.Option(
        None, help=ALLOCATOR_HELP + " (default: the scenario's, else alliance)"
    ),
    view: bool = typer.Option(False, help="follow the run live in the browser"),
    router: bool | None = typer.Option(
        None,
        "--router/--peer",
        help="every process a client of a Zenoh router the launcher starts, or peers"
        " (default: a router in lockstep and for teams of more than 24, else peers)",
    ),
    secure: bool = typer.Option(
        False, help="mutual TLS on every link, with credentials made for the run (<out>/keys)"
    ),
    keys: Path | None = typer.Option(None, help=BUNDLE_HELP),
    deployment: Path | None = typer.Option(
        None,
        help="start the fleet across machines, through the host daemons of this deployment"
        " file (its run directory: <out>/<--run>)",
    ),
    run: str | None = typer.Option(
        None, help="with --deployment: the run's name under its out (default: date and time)"
    ),
    report: bool = typer.Option(
        True, help="draw the report's figures and page (later: alliance report RUN_DIR)"
    ),
) -> None:
    """Run a fault-injection scenario against a fleet and judge it.

    Exit status: 0 every expectation holds, 1 one does not, 2 a bad input, 3 interrupted
    (SIGINT, SIGTERM), 4 the recorder died, 5 an agent crashed (verdict error; unless the
    scenario says ``crashes = "expected"``)."""
    from alliance_net.errors import ConfigError

    if list_:
        _list_scenarios()
        return
    from alliance_app import runs
    from alliance_app.attach import attach as attach_to
    from alliance_app.up import FleetRun
    from alliance_net.missions import default_package
    from chaos.fleet import Fleet
    from chaos.scenario import load_checked
    from robot_agent.mission import check_names, load_mission

    try:
        if scenario is None:
            scenario = default_package().default_scenario
        sc, m = load_checked(scenario, seed, allocator)
        check_names(load_mission(sc.mission, sc.world or None))
        fleet: Fleet
        if attach is not None:
            fleet = attach_to(attach, m, typer.echo)
        else:
            plan = runs.plan_for(
                sc,
                out,
                restart_recorder=restart_recorder,
                restart_crashed=restart_crashed,
                router=router,
                secure=secure,
            )
            if keys is not None and deployment is None:
                raise ValueError("--keys: a host's credentials for --deployment (give one)")
            if deployment is not None:
                if out is not None or router is not None or secure:
                    raise ValueError(
                        "--out, --router and --secure: with --deployment the deployment file"
                        " says these (out, its router, secure)"
                    )
                plan.deployment, deployed_mission = _load_deployment(deployment, keys)
                if deployed_mission.name != m.name:
                    raise ValueError(
                        f"{deployment}: the deployment runs mission {deployed_mission.name!r},"
                        f" the scenario is for {m.name!r}"
                    )
                plan.run = run
            fleet = FleetRun(plan, m, typer.echo)
        rerun = f"alliance chaos {scenario} --seed {{seed}}"
        if sc.allocator != "alliance":
            rerun += f" --allocator {sc.allocator}"
        if deployment is not None:
            rerun += f" --deployment {deployment}"
        verdict = runs.execute(sc, fleet, typer.echo, m, rerun=rerun, view=view, report=report)
    except (ConfigError, ValueError, RuntimeError) as exc:
        _fail(exc)
    raise typer.Exit(verdict.exit_status)


@app.command("compare")
def compare_cmd(
    scenarios: list[str] = typer.Argument(..., help="scenario files or shipped scenario names"),
    allocators: str = typer.Option(
        "alliance,auction,central", help="the allocators to run each scenario under"
    ),
    seeds: str = typer.Option("1-3", help="the seeds of each (1-5, 1,3,7)"),
    hog: bool = typer.Option(False, help="a busy loop on every core in every other run"),
    out: Path | None = typer.Option(
        None, help="directory of the runs (default: runs/compare-<time>)"
    ),
) -> None:
    """ALLIANCE against the alternatives: every scenario under every allocator and seed, in
    lockstep (each a whole fleet of processes), measured the same way.

    Prints one table (per scenario and allocator: pass rate, median completion time,
    median takeover latency after the first fault, allocation messages per robot per
    second, idle fraction), writes compare.csv, runs.csv and compare.png in the run
    directory, and ends with ``compare: <runs> runs; alliance <a> passed, ...``."""
    import time

    from alliance_app.compare import compare, parse_seeds
    from alliance_net.errors import ConfigError
    from chaos.scenario import load_checked

    names = [a.strip() for a in allocators.split(",") if a.strip()]
    try:
        for sc in scenarios:
            for a in names:
                load_checked(sc, allocator=a)  # every error before any fleet starts
        directory = out or Path("runs") / f"compare-{time.strftime('%Y%m%d-%H%M%S')}"
        compare(scenarios, names, parse_seeds(seeds), directory, hog, typer.echo)
    except (ConfigError, ValueError) as exc:
        _fail(exc)


def _list_scenarios() -> None:
    from alliance_net.errors import load_toml
    from alliance_net.missions import installed

    for pkg in installed().values():
        for name, path in pkg.scenario_paths().items():
            description = str(load_toml(path, "scenario").get("description", ""))
            typer.echo(f"{name:20s} {pkg.name:16s} {description}")


@app.command()
def missions() -> None:
    """List the installed missions: their robot types, robots and scenarios."""
    from alliance_net.errors import ConfigError
    from alliance_net.missions import installed
    from robot_agent.mission import load_mission

    try:
        packages = installed()
        for name, pkg in packages.items():
            m = load_mission(name)
            typer.echo(f"{name}: {pkg.description}".rstrip(": "))
            for body in sorted({m.bodies[r] for r in m.robots}):
                ids = [r for r in m.robots if m.bodies[r] == body]
                sets = ", ".join(s.name for s in m.sets[body])
                typer.echo(f"  robot type {body}: robots {', '.join(ids)}; behavior sets {sets}")
            scenarios = ", ".join(pkg.scenario_paths()) or "none"
            typer.echo(f"  scenarios: {scenarios}")
    except ConfigError as exc:
        _fail(exc)


@app.command()
def diff(
    run_a: Path = typer.Argument(..., help="a run directory (or its verdict.json)"),
    run_b: Path = typer.Argument(..., help="another run directory (or its verdict.json)"),
) -> None:
    """Say where two runs' decisions first differ (exit 0: the same digest, 1: they differ)."""
    from chaos.digest import decision_digest, first_difference

    def digest(p: Path) -> dict[str, object]:
        from alliance_net.record import Record

        d = p.parent if p.name == "verdict.json" else p
        verdict = d / "verdict.json"
        if verdict.exists():
            import json

            data = json.loads(verdict.read_text()).get("digest")
            if isinstance(data, dict) and data:
                return data
        return decision_digest(Record(d))

    try:
        a, b = digest(run_a), digest(run_b)
    except (OSError, ValueError) as exc:
        _fail(exc)
    where = first_difference(a, b)
    if where is None:
        typer.echo(f"the same decisions: digest {str(a.get('sha256'))[:16]}")
        return
    typer.echo(where)
    raise typer.Exit(1)


@app.command()
def report(directory: Path = typer.Argument(..., help="a run directory")) -> None:
    """Draw a run's figures (PNG) and one HTML page from its record; print the page's path."""
    from alliance_app.report import draw

    try:
        typer.echo(str(draw(directory)))
    except (OSError, ValueError) as exc:
        _fail(exc)


@app.command("log")
def log_cmd(
    directory: Path = typer.Argument(..., help="a run directory"),
    robot: str | None = typer.Option(None, help="only messages from or about this robot"),
    key: str | None = typer.Option(
        None, help="only keys matching this pattern (relative, * and **)"
    ),
    since: float | None = typer.Option(None, help="only from this sim time on"),
    until: float | None = typer.Option(None, help="only up to this sim time"),
    limit: int | None = typer.Option(None, help="print at most this many"),
    raw: bool = typer.Option(
        False, help="every entry as recorded, each copy of a mission event included"
    ),
    spans: bool = typer.Option(
        False,
        "--spans",
        help="each robot's activations instead: behavior set, task, start, end, why it ended",
    ),
) -> None:
    """Print (a filtered part of) a run's record, one message per line.

    A mission event sent several times (its mission's ``event_copies``) is printed once,
    as the record reader and the checks count it; ``--raw`` prints every copy. Every line
    starts with its sim time (``~``: a join or leave, at the sim time of the message
    recorded before it). With
    ``--spans``, one line per activation of a behavior set (``--robot``, ``--since``,
    ``--until`` and ``--limit`` apply)."""
    import msgspec

    from alliance_net.keys import key_matches
    from alliance_net.messages import MissionEvent
    from alliance_net.record import Record

    try:
        rec = Record(directory)
    except (OSError, ValueError) as exc:
        _fail(exc)
    if spans:
        _print_spans(rec, robot, since, until, limit)
        return
    printed = 0
    last_sim = 0.0
    seen_events: set[tuple[str, int, float]] = set()
    for e, m in rec.decoded():
        sim = getattr(m, "sim_time", None)
        if m is not None and hasattr(m, "trace"):
            sim = m.trace.now
        near = sim is None  # (a join or leave: the sim time of the message before it)
        if sim is None:
            sim = last_sim
        else:
            last_sim = max(last_sim, sim)
        rel = rec.keys.relative(e.key) if e.key.startswith(rec.keys.prefix) else e.key
        if key is not None and not key_matches(key, rel):
            continue
        if isinstance(m, MissionEvent) and not raw:
            ident = (m.robot, m.seq, m.sim_time)
            if ident in seen_events:
                continue
            seen_events.add(ident)
        if since is not None and sim is not None and sim < since:
            continue
        if until is not None and sim is not None and sim > until:
            continue
        if robot is not None and robot not in rel.split("/") and getattr(m, "robot", None) != robot:
            continue
        body = (
            msgspec.json.encode(m).decode()
            if m is not None
            else ("" if e.kind != "msg" else f"<{len(e.payload)} bytes undecodable>")
        )
        stamp = f"~{sim:8.2f}" if near else f"{sim:9.2f}"
        typer.echo(f"{stamp} {e.kind:5s} {rel} {body}")
        printed += 1
        if limit is not None and printed >= limit:
            break


def _print_spans(
    rec: Any, robot: str | None, since: float | None, until: float | None, limit: int | None
) -> None:
    """One line per activation: robot, set, task, start, end, length and end reason."""
    shown = [
        s
        for s in rec.spans()
        if (robot is None or s.robot == robot)
        and (since is None or s.end >= since)
        and (until is None or s.start <= until)
    ][:limit]
    if not shown:
        typer.echo("no activations in the record" + (f" of {robot}" if robot else ""))
        return
    w_robot = max(5, *(len(s.robot) for s in shown))
    w_set = max(12, *(len(s.behavior_set) for s in shown))
    w_task = max(4, *(len(s.task) for s in shown))
    typer.echo(
        f"{'robot':{w_robot}}  {'behavior set':{w_set}}  {'task':{w_task}}  "
        f"{'start':>8}  {'end':>8}  {'length':>7}  ended by"
    )
    for s in shown:
        typer.echo(
            f"{s.robot:{w_robot}}  {s.behavior_set:{w_set}}  {s.task:{w_task}}  "
            f"{s.start:8.2f}  {s.end:8.2f}  {s.length:7.2f}  {s.reason}"
        )


@app.command("view")
def view_cmd(
    directory: Path | None = typer.Argument(None, help="a run directory to replay"),
    attach: Path | None = typer.Option(
        None, "--attach", help="follow the running fleet of this run directory, live"
    ),
    host: str = typer.Option("127.0.0.1", help="address to serve on"),
    port: int = typer.Option(0, help="port to serve on (0: a free one)"),
    open_browser: bool = typer.Option(True, "--open/--no-open", help="open a browser on it"),
) -> None:
    """Show a run in the browser: the arena, active sets, motivations, faults, members."""
    import time
    import webbrowser

    from alliance_app.view import Live, Replay, Source, ViewServer

    if (directory is None) == (attach is None):
        _fail(ValueError("give a run directory to replay, or --attach RUN_DIR, not both"))
    try:
        source: Source
        if attach is not None:
            source = Live(attach)
        else:
            assert directory is not None
            if not (directory / "record.bin").exists():
                raise ValueError(f"{directory}: no record.bin (not a run directory)")
            source = Replay(directory)
        server = ViewServer(source, host, port)
    except (OSError, ValueError) as exc:
        _fail(exc)
    typer.echo(f"view: {server.url} ({'live' if attach else 'replay'}; Ctrl-C to stop)")
    if open_browser:
        webbrowser.open(server.url)
    from alliance_net.stopflag import StopFlag

    stop = StopFlag()
    stop.catch_signals()
    server.start()
    try:
        while not stop.is_set():
            time.sleep(0.2)
    finally:
        server.close()


@app.command("export")
def export_cmd(
    directory: Path = typer.Argument(..., help="a run directory"),
    mcap: Path = typer.Option(..., "--mcap", help="the MCAP file to write"),
) -> None:
    """Write a run's record as an MCAP file (Foxglove opens it): one channel per key, JSON
    with JSON schemas, at the recorder's wall time (sim time in each message), and a 3D
    scene of the arena (docs/export.md)."""
    from alliance_app.export import export

    if not (directory / "record.bin").exists():
        _fail(ValueError(f"{directory}: no record.bin (not a run directory)"))
    try:
        done = export(directory, mcap)
    except (OSError, ValueError) as exc:
        _fail(exc)
    typer.echo(
        f"record: {done.from_record} entries written ({done.undecoded} undecodable, kept as "
        f"msgpack); Foxglove 3D topics: {done.derived} messages"
    )
    typer.echo(f"exported {done.messages} messages on {done.channels} channels")


@bench_app.command("decision")
def bench_decision() -> None:
    """Cost of one decision tick per robot, for several fleet sizes."""
    from alliance_app.bench import decision

    decision.run(echo=typer.echo)


@bench_app.command("bus")
def bench_bus(
    repeats: int = typer.Option(3, min=1, help="alternating runs per mode (median reported)"),
) -> None:
    """Latency and throughput of the Zenoh bus between two processes, fault layer on and off."""
    from alliance_app.bench import bus

    bus.run(echo=typer.echo, repeats=repeats)


@bench_app.command("world")
def bench_world(
    robots: int = typer.Option(100, min=1, help="robots in the world"),
    sim_seconds: float | None = typer.Option(
        None, help="sim seconds to run (default 20, 5 over 100 robots)"
    ),
) -> None:
    """Physics steps per second and real-time factor of the world with N robots."""
    from alliance_app.bench import world

    world.run(robots, sim_seconds, echo=typer.echo)


@bench_app.command("fleet")
def bench_fleet(
    robots: int = typer.Option(30, min=1, help="agent processes"),
    duration: float = typer.Option(30.0, help="sim seconds to run"),
    time_scale: float = typer.Option(
        1.0, min=0.0, help="sim seconds per wall second; 0: lockstep, as fast as it goes"
    ),
    router: bool | None = typer.Option(
        None, "--router/--peer", help="force the topology (default: as alliance up picks)"
    ),
) -> None:
    """Start-up time, real-time factor, CPU and memory per agent, bus traffic of a fleet
    of N robots; prints ``fleet rtf: <x>`` last (sim s per wall s, start-up excluded)."""
    from alliance_app.bench import fleet

    try:
        fleet.run(robots, duration, echo=typer.echo, time_scale=time_scale, router=router)
    except RuntimeError as exc:
        _fail(exc)


@bench_app.command("replay")
def bench_replay(
    scenario: str = typer.Argument(..., help="a scenario file, or a shipped scenario's name"),
    runs: int = typer.Option(5, min=1, help="how many runs"),
    hog: bool = typer.Option(
        False, help="a busy loop on every core during every other run, the first included (3 of 5)"
    ),
    seed: int | None = typer.Option(None, help="the seed of every run (default: the scenario's)"),
    out: Path | None = typer.Option(
        None, help="keep every run's record under this folder (run-1, run-2, ...), for diff"
    ),
) -> None:
    """Run a scenario N times with one seed; the decision digests must all be the same."""
    from alliance_app.bench import replay

    digests = replay.replay(scenario, runs, hog, seed, echo=typer.echo, out=out)
    raise typer.Exit(0 if len(set(digests)) == 1 and all(digests) else 1)


@bench_app.command("passes")
def bench_passes(
    scenarios: list[str] = typer.Argument(
        None, help="scenario files or shipped names (default: every shipped scenario)"
    ),
    seeds: str = typer.Option("101-120", help="seeds to run each scenario at: 101-120, 5,31"),
    hog: bool = typer.Option(False, help="a busy loop on every core for the whole battery"),
    out: Path | None = typer.Option(None, help="keep every run's record under this folder"),
) -> None:
    """Run scenarios once per seed and count the runs that pass."""
    from alliance_app.bench import passes
    from alliance_net.missions import installed

    try:
        seed_list = passes.parse_seeds(seeds)
    except ValueError as exc:
        _fail(exc)
    names = list(scenarios or [])
    if not names:
        for pkg in installed().values():
            names.extend(pkg.scenario_paths())
    tallies = passes.passes(names, seed_list, hog, echo=typer.echo, out=out)
    raise typer.Exit(0 if all(not t.failed for t in tallies) else 1)


@bench_app.command("learning")
def bench_learning(
    seeds: int = typer.Option(20, min=1, help="independent teams"),
    explore: int = typer.Option(10, min=0, help="exploration trials before learning is applied"),
    exploit: int = typer.Option(5, min=1, help="trials with the learned parameters"),
) -> None:
    """L-ALLIANCE over successive trials: team completion time and specialization."""
    from alliance_net.testing.learning_trials import format_trials, run_trials

    for strict, label in (
        (False, "paper's δ_fast formulas"),
        (True, "strict categories (extension)"),
    ):
        stats = run_trials(seeds=seeds, explore=explore, exploit=exploit, strict_categories=strict)
        typer.echo(f"L-ALLIANCE, {label}:")
        typer.echo(format_trials(stats))
        typer.echo(
            f"learning {'strict' if strict else 'paper'}: first trial {stats[0].mean:.1f} s, "
            f"last trial {stats[-1].mean:.1f} s"
        )


def main() -> None:  # pragma: no cover
    app()
