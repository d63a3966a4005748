"""The in-process team of :mod:`alliance_app.testing`, with what the box pushing tests
also follow: each push (from the mission's ``pushed`` events), the box's displacement and
its worst heading error. Other missions' tests use it as it is."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from alliance_app.testing import Team
from alliance_app.testing import TeamRun as _Run
from alliance_net.messages import MissionEvent, WorldTruth


@dataclass
class TeamRun(_Run):
    pushes: list[tuple[float, str, str]] = field(default_factory=list)  # (time, robot, end)
    displacement: float = 0.0
    max_heading_error: float = 0.0


class InProcessTeam(Team):
    run_info: TeamRun

    def __init__(
        self,
        mission: str = "box_pushing",
        seed: int = 1,
        knowledge_dir: Path | None = None,
        world: str | None = None,
    ) -> None:
        super().__init__(mission, seed, knowledge_dir, world)
        self.run_info = TeamRun()

    def on_event(self, m: MissionEvent) -> None:
        if m.kind == "pushed":
            self.run_info.pushes.append((m.sim_time, m.robot, str(m.data.get("end"))))

    def on_step(self, truth: WorldTruth) -> None:
        info = self.run_info
        info.displacement = truth.progress.get("box.displacement", 0.0)
        err = abs(truth.progress.get("box.heading_error", 0.0))
        info.max_heading_error = max(info.max_heading_error, err)
