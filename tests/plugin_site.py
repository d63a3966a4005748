"""Mission packages this repository has never heard of, installed onto a temporary path.

Each package of tests/plugin_mission is copied to a temporary directory beside a
``.dist-info`` that declares its ``alliance.missions`` entry point, which is how pip lays
out an installed distribution; every process of a fleet finds them through PYTHONPATH.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent / "plugin_mission"
PACKAGES = {
    "toy_mission": "toy_goal",  # written to docs/writing-a-mission.md
    "legacy_toy": "toy_legacy",  # the same, as written before typed arguments
    "crashing_mission": "toy_crash",  # a behavior that raises mid-run
}
"""Package folder → the entry point (mission) it declares."""


def install(root: Path) -> Path:
    """Every package of tests/plugin_mission, installed under ``root``; returns ``root``."""
    for package, entry in PACKAGES.items():
        shutil.copytree(
            HERE / package, root / package, ignore=shutil.ignore_patterns("__pycache__")
        )
        info = root / f"{package}-0.1.dist-info"
        info.mkdir(parents=True)
        name = package.replace("_", "-")
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
        (info / "entry_points.txt").write_text(
            f"[alliance.missions]\n{entry} = {package}:MISSION\n"
        )
    return root


def alliance(site: Path, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """``alliance ARGS`` with the packages of ``site`` installed."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return subprocess.run(
        [sys.executable, "-m", "alliance_app", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        env=env,
    )
