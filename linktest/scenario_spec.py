"""What a scenario file says, once read and checked (linktest.scenario reads it): the fleet,
the mission, the faults, the expectations and how an outcome is held against them, and what
flying it gave (`ScenarioResult`). Its constants are the ranges the reader checks against.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gcs.guidance import GuidanceParams
from gcs.guidance.params import WEIGHT_RANGE
from gcs.option_ranges import MAX_SYSIDS_PER_NETWORK
from linktest.faults import Fault
from linktest.outcome import Outcome
from linkwire.argtypes import RangedFloat, RangedInt

#: A scenario file's name ends so (pytest collects such files; `link-gcs test` reads them).
SUFFIX = ".scenario.toml"
#: The ranges of the numbers the command line does not have.
CAPTURE_DISTANCE_M = RangedFloat(0.0, 10.0, "m", lo_open=True)
LATENCY_MS = RangedFloat(0.0, 60_000.0, "ms")
WEIGHT = RangedFloat.of(WEIGHT_RANGE)  # unnamed: `guidance.Wa: must not be negative`
AT_S = RangedFloat(0.0, 86_400.0, "s")
SEPARATION_M = RangedFloat(0.0, 1e6, "m")
COUNT_RANGE = RangedInt(1, MAX_SYSIDS_PER_NETWORK)
TALLY = RangedInt(0, 1_000_000)
VERDICTS = ("linked", "partial", "failed")
#: The speed limit of the guidance when [guidance] does not set it (as link-gcs run's).
DEFAULT_SPEED_LIMIT_M_S = 5.0
#: Words that turn an optional guidance extension off (TOML has no null).
OFF = "off"


class ScenarioError(ValueError):
    """A scenario file that cannot be flown: `FILE: KEY: what is wrong`, one line."""

    def __init__(self, file: str, key: str, message: str) -> None:
        self.file, self.key, self.message = file, key, " ".join(message.split())
        super().__init__(f"{file}: {key}: {self.message}" if key else f"{file}: {self.message}")


# --- what a scenario says --------------------------------------------------------------------
@dataclass(frozen=True)
class FleetSpec:
    """[fleet]: the simulated fleet (ignored against real vehicles)."""

    count: int = 4
    autopilot: str = "px4"
    seed: int = 1
    positions: Path | None = None  # resolved against the scenario file's directory
    latches: bool = True
    capture_distance_m: float = 0.10
    estimator_noise: str = "off"
    loss_pct: float = 0.0
    latency_ms: float = 0.0


@dataclass(frozen=True)
class MissionSpec:
    """[mission]: how the station flies (deadlines in simulated seconds)."""

    altitude_m: float = 10.0
    phase_timeout_s: float = 300.0
    preflight_timeout_s: float = 60.0
    lost_timeout_s: float = 3.0
    on_failsafe: str = "reengage"
    rejoin: bool = True
    land: bool = False
    timeout_s: float = 1200.0  # the whole run's deadline; past it the mission is aborted


@dataclass(frozen=True)
class FaultSpec:
    """One [[fault]]: `kind` on `vehicle` (None: every vehicle), `at_s` simulated seconds after
    phase `phase` started; undone at `clear_at_s` when given. `index` counts from 1."""

    index: int
    kind: Fault
    vehicle: int | None
    at_s: float
    phase: int = 1
    value: float | None = None
    clear_at_s: float | None = None
    from_deg: float = 0.0  # a wind's direction (where it blows from, clockwise from north)

    @property
    def key(self) -> str:
        return f"fault[{self.index}]"

    def describe(self) -> str:
        who = "every vehicle" if self.vehicle is None else f"vehicle {self.vehicle}"
        amount = "" if self.value is None else f" {self.value:g}"
        return f"{self.kind.value}{amount} on {who} at phase {self.phase} + {self.at_s:g} s"


@dataclass(frozen=True)
class Expect:
    """[expect]: what the outcome must be; None: not checked."""

    linked: bool | None = None
    verdict: str | None = None
    max_total_time_s: float | None = None
    min_separation_m: float | None = None
    lost_vehicles: tuple[int, ...] | None = None
    max_collisions: int | None = None
    max_true_collisions: int | None = None
    phases: int | None = None
    max_failsafes: int | None = None
    max_commands_refused: int | None = None

    def failures(self, outcome: Outcome) -> list[str]:
        """The expectations the outcome misses, one line each."""
        bad: list[str] = []
        if self.linked is not None and outcome.linked != self.linked:
            bad.append(f"expect.linked: {toml_bool(outcome.linked)}, expected "
                       f"{toml_bool(self.linked)}{_why(outcome)}")
        if self.verdict is not None and outcome.verdict != self.verdict:
            bad.append(f"expect.verdict: {outcome.verdict!r}, expected {self.verdict!r}"
                       f"{_why(outcome)}")
        if self.max_total_time_s is not None and outcome.total_time_s > self.max_total_time_s:
            bad.append(f"expect.max_total_time_s: {outcome.total_time_s:g} s > "
                       f"{self.max_total_time_s:g} s")
        if self.min_separation_m is not None:
            sep = outcome.min_nonmate_separation_m
            if sep is None:
                bad.append("expect.min_separation_m: no separation was measured")
            elif sep < self.min_separation_m:
                bad.append(f"expect.min_separation_m: {sep:g} m < {self.min_separation_m:g} m")
        if self.lost_vehicles is not None and sorted(outcome.lost_vehicles) != sorted(
                self.lost_vehicles):
            bad.append(f"expect.lost_vehicles: {sorted(outcome.lost_vehicles)}, expected "
                       f"{sorted(self.lost_vehicles)}")
        for name, got in (("max_collisions", outcome.collisions),
                          ("max_true_collisions", outcome.true_collisions),
                          ("max_failsafes", len(outcome.failsafes)),
                          ("max_commands_refused", len(outcome.commands_refused))):
            most = getattr(self, name)
            if most is not None and got is not None and got > most:
                bad.append(f"expect.{name}: {got} > {most}")
        if self.phases is not None and len(outcome.phases) != self.phases:
            bad.append(f"expect.phases: {len(outcome.phases)} phases flown, expected "
                       f"{self.phases}")
        return bad


def toml_bool(value: bool) -> str:
    return "true" if value else "false"


def _why(outcome: Outcome) -> str:
    why = outcome.error or "; ".join(outcome.reasons)
    return f" ({why})" if why else ""


@dataclass(frozen=True)
class Scenario:
    """A checked scenario file."""

    path: Path
    name: str
    description: str
    fleet: FleetSpec
    mission: MissionSpec
    guidance: GuidanceParams
    faults: tuple[FaultSpec, ...]
    expect: Expect
    display: str = ""  # the file as messages name it

    @property
    def file(self) -> str:
        return self.display or self.path.name


@dataclass
class ScenarioResult:
    """What flying a scenario gave: the outcome (None when skipped) and the failed
    expectations (and faults that could not be injected), one line each."""

    scenario: Scenario
    outcome: Outcome | None
    failures: list[str] = field(default_factory=list)
    skipped: str | None = None
    injected: list[str] = field(default_factory=list)  # "t=... s: fault[1]: ..." lines

    @property
    def passed(self) -> bool:
        return self.skipped is None and not self.failures

    @property
    def run_dir(self) -> Path | None:
        return None if self.outcome is None else self.outcome.run_dir


