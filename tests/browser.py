"""A real browser for the view's tests: headless Chromium (a Debian package, installed by
``scripts/install-chromium.sh``, which ``.ci/run`` calls)."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import pytest

OUTPUT = Path(os.environ.get("ALLIANCE_TEST_OUTPUT", Path(__file__).parent.parent / "test-output"))
"""Where the browser tests put their screenshots."""


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("ALLIANCE_NO_BROWSER") == "1":
        pytest.skip("ALLIANCE_NO_BROWSER=1: no browser on this machine")
    pytest.fail("no Chromium: run scripts/install-chromium.sh (or set ALLIANCE_NO_BROWSER=1)")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    with tempfile.TemporaryDirectory(prefix="chromium-") as profile:
        return subprocess.run(
            [
                chromium(),
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                f"--user-data-dir={profile}",
                *args,
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )


def page_state(url: str, budget_ms: int = 8000) -> dict[str, Any]:
    """Load ``url``, let its scripts run for ``budget_ms`` of virtual time, and return the
    JSON the page keeps in its ``#view-state`` element."""
    proc = _run(f"--virtual-time-budget={budget_ms}", "--dump-dom", url)
    found = re.search(r'<pre id="view-state"[^>]*>(.*?)</pre>', proc.stdout, re.S)
    assert found, f"no #view-state in the page (exit {proc.returncode}): {proc.stderr[-800:]}"
    state: dict[str, Any] = json.loads(html.unescape(found.group(1)))
    return state


def screenshot(url: str, name: str, budget_ms: int = 8000) -> Path:
    OUTPUT.mkdir(parents=True, exist_ok=True)
    target = OUTPUT / name
    proc = _run(
        f"--virtual-time-budget={budget_ms}",
        "--window-size=1300,640",
        f"--screenshot={target}",
        url,
    )
    assert target.exists(), proc.stderr[-800:]
    return target
