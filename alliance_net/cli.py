"""The ``alliance`` command line."""

from __future__ import annotations

import typer

app = typer.Typer(
    help="ALLIANCE / L-ALLIANCE fault-tolerant multi-robot teams over Eclipse Zenoh.",
    no_args_is_help=True,
    add_completion=False,
)
bench_app = typer.Typer(help="Benchmarks that print figures.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


@app.command()
def demo(
    kill_at: float = typer.Option(45.0, help="sim time (s) at which robot B is seized"),
    revive_at: float = typer.Option(120.0, help="sim time (s) at which B is added back"),
    until: float = typer.Option(200.0, help="length of the run (sim s)"),
) -> None:
    """Box pushing decisions of two R-2s in one process, with B seized and added back."""
    from alliance_net import demo as demo_mod

    if not 0.0 < kill_at < revive_at < until:
        raise typer.BadParameter("need 0 < --kill-at < --revive-at < --until")
    ok = demo_mod.run(kill_at=kill_at, revive_at=revive_at, until=until, echo=typer.echo)
    raise typer.Exit(0 if ok else 1)


def _bus_config(listen: list[str], connect: list[str], lease_ms: int) -> object:
    from alliance_net.bus.config import BusConfig

    return BusConfig(
        listen=tuple(listen) or ("tcp/127.0.0.1:0",), connect=tuple(connect), lease_ms=lease_ms
    )


@app.command()
def world(
    world_file: str = typer.Argument("box_pushing", help="a world file, or a shipped world's name"),
    fleet: str = typer.Option("default", help="fleet name (the key prefix is alliance/<fleet>)"),
    listen: list[str] = typer.Option([], help="Zenoh endpoint to listen on (repeatable)"),
    connect: list[str] = typer.Option([], help="Zenoh endpoint to connect to (repeatable)"),
    lease_ms: int = typer.Option(1000, help="Zenoh lease: how soon a frozen peer is noticed"),
    time_scale: float = typer.Option(1.0, help="sim seconds per wall second; 0: lockstep"),
    seed: int | None = typer.Option(None, help="noise seed (default: the world file's)"),
    duration: float | None = typer.Option(None, help="stop after this many sim seconds"),
) -> None:
    """Run the world server process of a fleet."""
    import logging

    from alliance_net.bus.base import Member
    from alliance_net.bus.config import BusConfig
    from alliance_net.bus.zenoh_bus import ZenohBus
    from alliance_net.errors import ConfigError
    from alliance_net.keys import Keys
    from world_server.server import WorldServer
    from world_server.spec import find_world

    logging.basicConfig(level=logging.INFO, format="%(asctime)s world %(message)s")
    try:
        spec = find_world(world_file)
    except ConfigError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    config = _bus_config(listen, connect, lease_ms)
    assert isinstance(config, BusConfig)
    bus = ZenohBus(Keys(fleet), Member("world", "world"), config)
    try:
        server = WorldServer(spec, bus, time_scale=time_scale, seed=seed)
        server.install_signal_handlers()
        server.run(duration)
    finally:
        bus.close()


@bench_app.command("decision")
def bench_decision() -> None:
    """Cost of one decision tick per robot, for several fleet sizes."""
    from alliance_net.bench import decision

    decision.run(echo=typer.echo)


@bench_app.command("bus")
def bench_bus(
    repeats: int = typer.Option(3, min=1, help="alternating runs per mode (median reported)"),
) -> None:
    """Latency and throughput of the Zenoh bus between two processes, fault layer on and off."""
    from alliance_net.bench import bus

    bus.run(echo=typer.echo, repeats=repeats)


@bench_app.command("world")
def bench_world(
    robots: int = typer.Option(100, min=1, help="robots in the world"),
    sim_seconds: float | None = typer.Option(
        None, help="sim seconds to run (default 20, 5 over 100 robots)"
    ),
) -> None:
    """Physics steps per second and real-time factor of the world with N robots."""
    from alliance_net.bench import world

    world.run(robots, sim_seconds, echo=typer.echo)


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
