"""What a scripted mission did, as its run directory's summary.json says it: the `Outcome`
and its `PhaseOutcome`s. Plain data: `Mission` (mission.py) makes one, a scenario's
expectations (scenario_spec.py) are held against one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.mission.events import Failsafe, MissionEvent


@dataclass(frozen=True)
class PhaseOutcome:
    index: int
    duration_s: float | None  # None: the phase never ended (an abort, a failure)
    pairs: list[list[list[int]]]


@dataclass(frozen=True)
class Outcome:
    """What the mission did, as summary.json says it (the run directory is `run_dir`)."""

    linked: bool
    verdict: str  # linked, partial, failed (summary.json's "outcome")
    reasons: list[str]
    phases: list[PhaseOutcome]
    total_time_s: float
    min_nonmate_separation_m: float | None
    collisions: int  # the station's and the vehicles' reports (summary.json)
    lost_vehicles: list[int]
    left_mission: dict[int, str]
    failsafes: list[Failsafe]
    commands_refused: list[dict[str, Any]]
    error: str | None
    run_dir: Path
    summary: dict[str, Any] = field(repr=False)
    events: list[MissionEvent] = field(repr=False)
    #: link-sim's own count of true contacts (None against real vehicles).
    true_collisions: int | None = None
    #: Per vehicle (sysid), the MAVLink messages of its GCS channel: {"sent": n, "received":
    #: n} (link-sim's counts, summary.json's link_sim.messages; empty against real vehicles).
    messages: dict[int, dict[str, int]] = field(default_factory=dict)
