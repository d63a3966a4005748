"""The chaos controller: scenario files, and scenarios run against real fleets."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from alliance_net.errors import ConfigError
from alliance_net.missions import shipped
from chaos.expectations import stopped_deciding
from chaos.scenario import load_checked, load_scenario
from tests.fleet_helpers import assert_no_fleet_process_left, chaos, check_shipped_run, run_app
from tests.mcap_check import assert_sound_export
from tests.test_replay import REPLAYED

SHIPPED = [
    "box_nofault",
    "box_seize",
    "box_genghis",
    "box_readd",
    "box_partition",
    "box_cut",
    "box_loss",
    "box_loss_events",
    "box_jitter",
    "box_storm",
    "waste_nofault",
    "waste_finder_obstructed",
    "waste_mover_removed",
    "waste_reporter_removed",
    "waste_spill_changes",
    "patrol_nofault",
    "patrol_stuck_lossy",
    "patrol_join_die",
    "baton_relay",
    "baton_empty_bay",
    "baton_two_robots",
    "watch_storm",
]
LARGE = ["watch_storm"]
"""Thirty robots: run without drawing the report (it takes about as long as the run)."""
BY_HAND = ["watch_nofault"]
"""Shipped and passing, run by hand (missions/area_watch/README.md), not in the suite: a
minute and a half of a worker for what watch_storm, which the suite runs, shows too."""
EXPORT_CHECKED = {"waste_mover_removed": 10}
"""Runs whose MCAP export is checked too (box_seize's: tests/test_export.py): the file's
structure, every Foxglove message, every n-th JSON message of a channel against its
schema (about 6 s for waste_mover_removed; all of its 32,909 take 19 s)."""
NOT_PASSING_YET: list[str] = []
"""Shipped, run by hand, and failing today (see the README): not in the must-pass list."""
COMPARISON = [
    "box_loss_all_10",
    "box_loss_all_30",
    "box_loss_all_50",
    "box_dispatcher_dies",
    "waste_loss_all_30",
    "waste_partition",
    "waste_dispatcher_dies",
]
"""Shipped for ``alliance compare`` (every allocator; README, "ALLIANCE against the
alternatives"), run by it rather than by the suite: a dispatcher's death is meant to sink
the central baseline."""


def test_every_shipped_scenario_is_listed_here() -> None:
    assert sorted(shipped("scenario")) == sorted(SHIPPED + BY_HAND + NOT_PASSING_YET + COMPARISON)
    assert set(REPLAYED) <= set(SHIPPED)
    folder = Path(__file__).parent.parent / "missions"
    files = [p.stem for p in folder.glob("*/scenarios/*.toml")]
    assert sorted(files) == sorted(SHIPPED + BY_HAND + NOT_PASSING_YET + COMPARISON)


def test_chaos_list_names_every_shipped_scenario() -> None:
    code, text = chaos("--list")
    assert code == 0, text
    listed = {line.split()[0] for line in text.splitlines() if line.strip()}
    assert listed == set(SHIPPED + BY_HAND + NOT_PASSING_YET + COMPARISON)


@pytest.mark.parametrize("name", SHIPPED + BY_HAND + NOT_PASSING_YET + COMPARISON)
def test_shipped_scenarios_load(name: str) -> None:
    assert load_scenario(name).name == name


def test_a_process_fault_takes_effect_when_its_victim_stops_deciding() -> None:
    ticks: list[tuple[float, str | None]] = [(round(0.1 * i, 1), None) for i in range(336)]
    restarted: list[tuple[float, str | None]] = [
        (round(0.1 * i, 1), None) for i in range(1100, 1200)
    ]
    assert stopped_deciding(ticks + restarted, 20.0) == 33.5  # sent at 20 s, dead at 33.5 s
    assert stopped_deciding(ticks + restarted, 40.0) is None  # not deciding then: can't tell
    assert stopped_deciding(ticks, 20.0) is None  # deciding to the record's end: can't tell


@pytest.mark.parametrize(
    ("text", "field", "expected"),
    [
        ('name = "x"\nmission = "box_pushing"\n', "duration", "required"),
        (
            'name = "x"\nmission = "m"\nduration = 10\n[[faults]]\nid = "a"\nkind = "kill"\nrobot = "r"\n',
            "faults[0]",
            "exactly one of 'at'",
        ),
        (
            'name = "x"\nmission = "m"\nduration = 10\n[[faults]]\nid = "a"\nkind = "explode"\nat = 1\n',
            "faults[0].kind",
            "one of kill, seize",
        ),
        (
            'name = "x"\nmission = "m"\nduration = 10\n[[faults]]\nid = "a"\nkind = "transport"\nat = 1\n',
            "faults[0].transport",
            "required",
        ),
        (
            'name = "x"\nmission = "m"\nduration = 10\n[[expect]]\nkind = "takeover"\nafter = "nope"\ntask = "t"\nwithin = 3\n',
            "expect[0].after",
            "the id of a fault",
        ),
    ],
)
def test_a_malformed_scenario_names_the_field(
    tmp_path: Path, text: str, field: str, expected: str
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(str(path))
    assert (info.value.source, info.value.field) == (str(path), field)
    assert expected in info.value.expected


HEAD = 'name = "x"\nmission = "box_pushing"\nduration = 100\n'


@pytest.mark.parametrize(
    ("text", "field", "expected"),
    [
        (
            HEAD + '[[faults]]\nid = "a"\nkind = "seize"\nrobot = "r2-nobody"\nat = 5\n',
            "faults[0].robot",
            "a robot of mission box_pushing",
        ),
        (
            HEAD + '[[faults]]\nid = "a"\nkind = "kill"\nrobot = "r2-left"\nat = 150\n',
            "faults[0].at",
            "within the scenario's duration",
        ),
        (
            HEAD
            + '[[faults]]\nid = "a"\nkind = "transport"\nat = 1\n'
            + 'transport = { kind = "delay", delay = 90 }\n',
            "faults[0].transport.delay",
            "<= 60",
        ),
        (
            HEAD
            + '[[faults]]\nid = "a"\nkind = "kill"\nrobot = "r2-left"\nat = 5\n'
            + '[[expect]]\nkind = "takeover"\nafter = "a"\ntask = "push-middle"\nwithin = 9\n',
            "expect[0].task",
            "a task of mission box_pushing",
        ),
        (
            HEAD
            + '[[faults]]\nid = "a"\nkind = "replace"\nrobot = "r2-left"\nby = "r2-right"\nat = 5\n',
            "faults[0].by",
            "a spare not in play",
        ),
        (
            HEAD
            + '[[faults]]\nid = "a"\nkind = "world"\nat = 5\n'
            + 'world = { kind = "add_body", robot = "x9", body_type = "Tank" }\n',
            "faults[0].world.body_type",
            "a body type",
        ),
        (
            HEAD + '[[faults]]\nid = "a"\nkind = "restart"\nrobot = "r2-left"\nat = 5\n',
            "faults[0].robot",
            "whose agent is not running",
        ),
        (
            HEAD
            + '[[faults]]\nid = "a"\nkind = "seize"\nrobot = "r2-left"\nat = 5\n'
            + '[[faults]]\nid = "b"\nkind = "add"\nrobot = "r2-left"\nat = 9\n',
            "faults[1].robot",
            "a spare robot of the world",
        ),
        (
            HEAD
            + '[[faults]]\nid = "a"\nkind = "add"\nrobot = "genghis"\nat = 5\n'
            + '[[faults]]\nid = "b"\nkind = "add"\nrobot = "genghis"\nat = 9\n',
            "faults[1].robot",
            "a spare not in play",
        ),
        (
            HEAD
            + '[[faults]]\nid = "a"\nkind = "kill"\n'
            + 'when = { activated = { robot = "r2-left", task = "push-left" } }\n',
            "faults[0].robot",
            "the robot a kill acts on",
        ),
        (
            HEAD + '[[expect]]\nkind = "value"\nkey = "box.speed"\nmax = 1\n',
            "expect[0].key",
            "a ground-truth key",
        ),
        (
            HEAD + '[[expect]]\nkind = "predicate"\nfunction = "no_such_check"\n',
            "expect[0].function",
            "no_such_check",
        ),
        (
            'name = "x"\nmission = "no_such_mission"\nduration = 10\n',
            "mission",
            "one of the shipped missions",
        ),
        (
            'name = "x"\nmission = "baton_passing"\nworld = "no_such_world"\nduration = 10\n',
            "world",
            "one of the shipped worlds",
        ),
    ],
)
def test_a_scenario_is_checked_against_its_mission(
    tmp_path: Path, text: str, field: str, expected: str
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_checked(str(path))
    assert (info.value.source, info.value.field) == (str(path), field)
    assert expected in info.value.expected


def test_a_scenario_may_run_its_mission_in_another_world() -> None:
    sc, mission = load_checked("baton_two_robots")
    assert sc.world == "baton_pair" and mission.world.name == "baton_pair"
    assert mission.starting_robots == ["r1", "r3"]
    _sc, own = load_checked("baton_relay")
    assert own.world.name == "baton_passing" and own.starting_robots == ["r1", "r2", "r3"]


def test_a_scenario_that_does_not_fit_its_mission_fails_before_any_process_starts(
    tmp_path: Path,
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(HEAD + '[[faults]]\nid = "a"\nkind = "seize"\nrobot = "r2-nobody"\nat = 5\n')
    out = tmp_path / "run"
    code, text = chaos(str(path), "--out", str(out))
    assert code == 2, text
    assert f"error: {path}: faults[0].robot: a robot of mission box_pushing" in text
    assert not out.exists()  # no fleet was started


@pytest.mark.parametrize("name", SHIPPED + BY_HAND + NOT_PASSING_YET)
def test_shipped_scenarios_fit_their_mission(name: str) -> None:
    sc, mission = load_checked(name)
    assert sc.name == name and mission.name == sc.mission


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in SHIPPED if n not in REPLAYED and n not in LARGE])
def test_a_shipped_scenario_passes(tmp_path: Path, name: str) -> None:
    """Every shipped scenario passes (those of REPLAYED: in tests/test_replay.py, whose
    first run of each makes these checks)."""
    out = tmp_path / name
    code, text = chaos(name, "--out", str(out))
    try:
        check_shipped_run(name, out, code, text)
        if name in EXPORT_CHECKED:
            assert_sound_export(out, tmp_path / f"{name}.mcap", every=EXPORT_CHECKED[name])
    finally:
        assert_no_fleet_process_left(out)


@pytest.mark.slow
@pytest.mark.parametrize("name", LARGE)
def test_a_team_of_thirty_in_lockstep(tmp_path: Path, name: str) -> None:
    """Thirty agent processes. watch_storm: a third of them killed or seized, each on its
    area, and four more frozen: every dead robot's area is taken over and watched."""
    out = tmp_path / name
    code, text = chaos(name, "--out", str(out), "--no-report")
    try:
        assert code == 0, text
        verdict = json.loads((out / "verdict.json").read_text())
        assert verdict["passed"] is True
        assert sum(verdict["malformed"].values()) == 0, verdict["malformed"]
        for e in verdict["expectations"]:
            if e["name"].startswith("every dead robot"):
                assert e["evidence"]["deaths on a task"] >= 10, e
    finally:
        assert_no_fleet_process_left(out)


@pytest.mark.slow
def test_a_false_expectation_fails_with_its_evidence(tmp_path: Path) -> None:
    scenario = tmp_path / "impossible.toml"
    scenario.write_text(
        'name = "impossible"\nmission = "box_pushing"\nduration = 30.0\ntime_scale = 0.0\n'
        "[[faults]]\n"
        'id = "kill-left"\nkind = "kill"\nrobot = "r2-left"\nat = 5.0\n'
        "[[expect]]\n"
        'kind = "mission_complete"\nname = "done in 10 s"\nwithin = 10.0\n'
        "[[expect]]\n"
        'kind = "keeps_task"\nname = "r2-right keeps its end"\nrobot = "r2-right"\ntasks = ["push-right"]\n'
    )
    out = tmp_path / "run"
    code, text = chaos(str(scenario), "--out", str(out))
    try:
        assert code == 1, text
        verdict = json.loads((out / "verdict.json").read_text())
        assert verdict["passed"] is False
        first = verdict["expectations"][0]
        assert (first["name"], first["passed"]) == ("done in 10 s", False)
        assert first["evidence"]["completed_at"] is None and first["evidence"]["within"] == 10.0
        assert [i["id"] for i in verdict["injections"]] == ["kill-left"]
        assert "FAIL  done in 10 s" in text
    finally:
        assert_no_fleet_process_left(out)


@pytest.mark.slow
def test_a_battery_counts_the_passes_and_draws_the_report_of_a_failed_run(
    tmp_path: Path,
) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(
        'name = "short"\nmission = "box_pushing"\nduration = 20.0\ntime_scale = 0.0\n'
        "[[expect]]\n"
        'kind = "keeps_task"\nname = "r2-right keeps its end"\nrobot = "r2-right"\n'
        'tasks = ["push-right"]\n'
        "[[expect]]\n"
        'kind = "mission_complete"\nname = "done in 5 s"\nwithin = 5.0\n'
    )
    out = tmp_path / "battery"
    run = run_app("bench", "passes", str(scenario), "--seeds", "7,8", "--out", str(out))
    text = run.stdout + run.stderr
    assert run.returncode == 1, text
    lines = text.strip().splitlines()
    assert lines[-1] == "passes: 0 of 2 runs", text
    assert "short: 0 of 2 passed (failed at seed 7, 8)" in lines, text
    for seed in (7, 8):
        run_dir = out / f"short-{seed}"
        assert json.loads((run_dir / "verdict.json").read_text())["seed"] == seed
        assert f"report {run_dir / 'report.html'}" in text  # a failed run: drawn after it
        assert (run_dir / "activity.png").stat().st_size > 10_000
        assert_no_fleet_process_left(run_dir)


def test_a_random_schedule_is_seeded_and_expanded(tmp_path: Path) -> None:
    path = tmp_path / "random.toml"
    path.write_text(
        'name = "r"\nmission = "box_pushing"\nduration = 400\nseed = 11\n'
        "[[faults]]\n"
        'id = "chaos-kill"\nkind = "kill"\nat = 10.0\n'
        'repeat = { every = 60.0, spread = 20.0, count = 4, robots = ["r2-left", "r2-right"] }\n'
    )
    a, b = load_scenario(str(path)), load_scenario(str(path))
    assert a == b  # one seed, one schedule
    times = [f.at for f in a.faults]
    assert [f.id for f in a.faults] == [f"chaos-kill-{i}" for i in range(1, 5)]
    gaps = [t1 - t0 for t0, t1 in zip([10.0, *times], times, strict=False)]  # type: ignore[list-item]
    assert all(40.0 <= g <= 80.0 for g in gaps), gaps
    assert {f.robot for f in a.faults} <= {"r2-left", "r2-right"}
    path.write_text(path.read_text().replace("seed = 11", "seed = 12"))
    assert [f.at for f in load_scenario(str(path)).faults] != times


@pytest.mark.slow
@pytest.mark.parametrize("secure", [False, True], ids=["open", "secured"])
def test_a_scenario_attached_to_a_running_fleet(tmp_path: Path, secure: bool) -> None:
    import signal

    from alliance_net.waiting import wait_until
    from tests.fleet_helpers import finish, meta, running, start_up

    fleet_dir = tmp_path / "fleet"
    up = start_up(fleet_dir, "--time-scale", "2", *(["--secure"] if secure else []))
    try:
        assert wait_until(lambda: meta(fleet_dir).get("state") == "running", 120.0)
        scenario = tmp_path / "attached.toml"
        scenario.write_text(
            'name = "attached"\nmission = "box_pushing"\nduration = 40.0\n'
            "[[faults]]\n"
            'id = "kill-right"\nkind = "kill"\nrobot = "r2-right"\nat = 15.0\n'
            "[[expect]]\n"
            'kind = "takeover"\nname = "the survivor takes the right end"\nafter = "kill-right"\n'
            'task = "push-right"\nrobot = "r2-left"\nwithin = 12.0\n'
        )
        code, text = chaos(str(scenario), "--attach", str(fleet_dir))
        assert code == 0, text
        assert "attached to fleet" in text
        verdict = json.loads((fleet_dir / "verdict.json").read_text())
        assert verdict["passed"] is True
        victim = next(p for p in meta(fleet_dir)["processes"] if p["id"] == "r2-right")
        assert not running(victim["pid"])  # killed by the attached controller
        assert bool(meta(fleet_dir).get("keys")) == secure  # (the chaos role's credentials)
    finally:
        if up.poll() is None:
            up.send_signal(signal.SIGTERM)
        finish(up, 120.0)
    assert_no_fleet_process_left(fleet_dir)


def test_a_check_named_as_earlier_versions_did_is_the_missions_own(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(
        HEAD + '[[expect]]\nkind = "predicate"\nfunction = "chaos.checks:returns_to_one_end"\n'
    )
    sc, _mission = load_checked(str(path))
    from chaos.expectations import find_check

    fn = find_check(sc.expect[0].function, "box_pushing")  # type: ignore[union-attr]
    assert fn.__module__ == "missions.box_pushing.checks"


@pytest.mark.slow
def test_the_missions_checks_find_their_faults_whatever_their_ids(tmp_path: Path) -> None:
    """box_readd with other fault ids and another victim: its check finds the seize and the
    restart by their kind and robot, not by name."""
    text = (Path(shipped("scenario")["box_readd"])).read_text()
    text = text.replace('"seize-right"', '"out"').replace('"back"', '"in-again"')
    text = text.replace('robot = "r2-right"', 'robot = "r2-left"')
    text = text.replace('task = "push-right"', 'task = "push-left"')
    text = text.replace('robot = "r2-left"\nwithin', 'robot = "r2-right"\nwithin')
    path = tmp_path / "readd_left.toml"
    path.write_text(text)
    out = tmp_path / "run"
    code, report = chaos(str(path), "--out", str(out))
    try:
        assert code == 0, report
        verdict = json.loads((out / "verdict.json").read_text())
        check = verdict["expectations"][-1]
        assert check["evidence"]["lost"] == "r2-left"
        assert set(check["evidence"]["alternation_alone"]) == {"r2-right"}
    finally:
        assert_no_fleet_process_left(out)


def test_a_repeat_may_start_at_its_time_and_pair_each_fault_with_its_recovery(
    tmp_path: Path,
) -> None:
    path = tmp_path / "storm.toml"
    path.write_text(
        HEAD
        + "[[faults]]\n"
        + 'id = "k"\nkind = "kill"\nrobot = "r2-left"\nat = 10.0\n'
        + 'repeat = { every = 30.0, count = 3, first = "at", recover_after = 8.0 }\n'
        + "[[faults]]\n"
        + 'id = "f"\nkind = "freeze"\nat = 5.0\n'
        + 'repeat = { every = 20.0, spread = 5.0, count = 2, robots = ["r2-left", "r2-right"], recover_after = 3.0 }\n'
    )
    sc, _m = load_checked(str(path))
    kills = [(f.id, f.kind, f.at, f.robot) for f in sc.faults if f.id.startswith("k-")]
    assert kills == [
        ("k-1", "kill", 10.0, "r2-left"),
        ("k-1-recover", "restart", 18.0, "r2-left"),
        ("k-2", "kill", 40.0, "r2-left"),
        ("k-2-recover", "restart", 48.0, "r2-left"),
        ("k-3", "kill", 70.0, "r2-left"),
        ("k-3-recover", "restart", 78.0, "r2-left"),
    ]
    freezes = {f.id: f for f in sc.faults if f.id.startswith("f-")}
    for i in (1, 2):
        fz, th = freezes[f"f-{i}"], freezes[f"f-{i}-recover"]
        assert th.kind == "thaw" and th.robot == fz.robot
        assert th.at == pytest.approx((fz.at or 0.0) + 3.0)
    times = [f.at for f in sc.faults]
    assert times == sorted(times)


def test_a_fault_without_a_recovery_cannot_ask_for_one(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(
        HEAD
        + '[[faults]]\nid = "r"\nkind = "restart"\nrobot = "r2-left"\nat = 5.0\n'
        + "repeat = { every = 10.0, count = 2, recover_after = 2.0 }\n"
    )
    with pytest.raises(ConfigError) as info:
        load_checked(str(path))
    assert info.value.field == "faults[0].repeat.recover_after"


def test_progress_in_every_window() -> None:
    from alliance_net.messages import WorldTruth
    from chaos.expectations import Outcome, _progresses
    from chaos.scenario import Progresses

    class Run:
        def __init__(self) -> None:
            self.fault_times: dict[str, float] = {}
            self.truths = [
                WorldTruth(
                    sim_time=t, progress={"box.displacement": min(0.01 * t, 0.3 + 0.001 * t)}
                )
                for t in range(0, 101)
            ]

    steady = Progresses(key="box.displacement", by=0.05, window=10.0)
    out: Outcome = _progresses(steady, Run())  # type: ignore[arg-type]
    assert not out.passed  # from about 33 s on it gains 0.01 per 10 s
    assert out.evidence["least_gain"] == pytest.approx(0.01, abs=1e-6)
    early = Progresses(key="box.displacement", by=0.05, window=10.0, until=30.0)
    assert _progresses(early, Run()).passed  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", range(30, 50))
def test_a_random_repeat_ends_with_the_scenario_whatever_the_seed(seed: int) -> None:
    """box_storm's random repeats draw times past its 600 s at some seeds (a freeze at
    597 s, thawed at 602 s): those are left out, not refused at load time."""
    sc, _m = load_checked("box_storm", seed)
    assert sc.faults and all(f.at is not None and f.at <= sc.duration for f in sc.faults)
    frozen = {f.id for f in sc.faults if f.kind == "freeze"}
    thawed = {f.id.removesuffix("-recover") for f in sc.faults if f.kind == "thaw"}
    assert thawed <= frozen  # no recovery without its fault
