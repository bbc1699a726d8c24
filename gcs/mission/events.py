"""Mission events: what happened, when (simulated seconds), one small frozen dataclass a kind.

Events are the mission's only output to the edges (events.jsonl, the terminal, MQTT). Every
event is a `MissionEvent` subclass: `t_s`, then the fields of its kind, read as attributes
(`event.vehicle`, `event.pair`). `to_json()` is the events.jsonl line and the MQTT payload:
`{"t_s": ..., "event": KIND, FIELD: VALUE, ...}` with the fields in the order declared here
(docs/run-directory.md, docs/mqtt.md); `event_from_json` reads such a line back.

Fields hold JSON's own shapes (lists, not tuples), so that a line read back is equal to the
event written. A pair is two ensembles, each a list of vehicle ids; an address is
[host, port].
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar

Ensemble = list[int]
Pair = list[list[int]]  # [ensemble a, ensemble b]
Address = list[Any]  # [host, port]


class EventKind(enum.Enum):
    MISSION_STARTED = "mission_started"
    PHASE_STARTED = "phase_started"
    PAIR_LINKED = "pair_linked"
    PHASE_COMPLETED = "phase_completed"
    COLLISION = "collision"
    MISSION_COMPLETED = "mission_completed"
    MISSION_ABORTED = "mission_aborted"
    # Over MAVLink (gcs.station):
    PREFLIGHT_OK = "preflight_ok"
    TAKEOFF_COMPLETE = "takeoff_complete"
    OFFBOARD_ENTERED = "offboard_entered"
    LATCH_ENGAGED = "latch_engaged"
    LATCH_NOT_ENGAGED = "latch_not_engaged"  # armed at delta, no engagement in time
    VIRTUAL_LINK = "virtual_link"
    VEHICLE_LOST = "vehicle_lost"
    VEHICLE_BACK = "vehicle_back"
    VEHICLE_HELD = "vehicle_held"
    FAILSAFE = "failsafe"
    HOLD = "hold"
    READY = "ready"
    MISSION_PAUSED = "mission_paused"
    MISSION_RESUMED = "mission_resumed"
    LANDED = "landed"
    # Reliability (docs/ground-station.md, "What the station promises"):
    STATION_STALLED = "station_stalled"  # the station's own loop did not run for a while
    STATION_LATE = "station_late"  # the station's telemetry too old to steer by: fleet held
    FLEET_SILENT = "fleet_silent"  # no mission vehicle heard at all: a link or fleet stall
    FLEET_HEARD = "fleet_heard"  # ... and heard again
    DUPLICATE_SYSID = "duplicate_sysid"  # a second source claims a mission vehicle's sysid
    ROUTE_CHANGED = "route_changed"  # a silent vehicle's sysid came back from a new address
    OTHER_GROUND_STATION = "other_ground_station"  # another station heard, or commanding
    FAILSAFE_RECOVERED = "failsafe_recovered"  # re-engaged in OFFBOARD/GUIDED
    VEHICLE_REJOINED = "vehicle_rejoined"  # a lost vehicle back in the mission
    COLLISION_REPORTED = "collision_reported"  # a vehicle's own collision report
    END_CONFIRMED = "end_confirmed"  # HOLD/LAND acknowledged or seen in every heartbeat
    VERDICT = "verdict"  # the mission's last event: linked, partial or failed, and why


@dataclass(frozen=True)
class MissionEvent:
    """The base of every event: when it happened (simulated s); `kind` names its class."""

    kind: ClassVar[EventKind]
    t_s: float

    def to_json(self) -> dict[str, Any]:
        """The events.jsonl line (and MQTT payload) of this event, JSON-ready."""
        out: dict[str, Any] = {"t_s": round(self.t_s, 6), "event": self.kind.value}
        for f in fields(self):
            if f.name != "t_s":
                out[f.name] = getattr(self, f.name)
        return out


# --- the linking controller's (gcs.mission.controller) ------------------------------------------
@dataclass(frozen=True)
class MissionStarted(MissionEvent):
    kind = EventKind.MISSION_STARTED
    vehicles: list[int]
    phases: int  # how many phases the plan expects


@dataclass(frozen=True)
class PhaseStarted(MissionEvent):
    kind = EventKind.PHASE_STARTED
    phase: int
    of: int
    agents: list[Ensemble]
    pairs: list[Pair]
    unmated: list[Ensemble]


@dataclass(frozen=True)
class PairLinked(MissionEvent):
    kind = EventKind.PAIR_LINKED
    phase: int
    pair: Pair
    distance_m: float
    by: str  # "distance": within delta; "latch": its capture; "standoff": no latch (below)
    #: by "standoff": the separation the pair linked within and is flown at (m); the line
    #: has the field only then.
    separation_m: float | None = None

    def to_json(self) -> dict[str, Any]:
        out = super().to_json()
        if self.separation_m is None:
            del out["separation_m"]
        return out


@dataclass(frozen=True)
class PhaseCompleted(MissionEvent):
    kind = EventKind.PHASE_COMPLETED
    phase: int
    duration_s: float  # linking time, pauses left out


@dataclass(frozen=True)
class Collision(MissionEvent):
    kind = EventKind.COLLISION
    vehicles: list[int]
    radius_m: float


@dataclass(frozen=True)
class MissionCompleted(MissionEvent):
    kind = EventKind.MISSION_COMPLETED
    phases: int
    ensemble: list[int]


@dataclass(frozen=True)
class MissionAborted(MissionEvent):
    kind = EventKind.MISSION_ABORTED
    reason: str


@dataclass(frozen=True)
class VehicleLost(MissionEvent):
    kind = EventKind.VEHICLE_LOST
    vehicle: int
    reason: str


# --- the ground station's (gcs.station) --------------------------------------------------------
@dataclass(frozen=True)
class PreflightOk(MissionEvent):
    kind = EventKind.PREFLIGHT_OK
    vehicles: list[int]
    reference: list[float]  # the common frame's origin: lat (deg), lon (deg), alt AMSL (m)


@dataclass(frozen=True)
class TakeoffComplete(MissionEvent):
    kind = EventKind.TAKEOFF_COMPLETE
    altitude_m: float


@dataclass(frozen=True)
class OffboardEntered(MissionEvent):
    kind = EventKind.OFFBOARD_ENTERED


@dataclass(frozen=True)
class LatchEngaged(MissionEvent):
    kind = EventKind.LATCH_ENGAGED
    pair: Pair
    vehicles: list[int]  # the two members latched


@dataclass(frozen=True)
class LatchNotEngaged(MissionEvent):
    kind = EventKind.LATCH_NOT_ENGAGED
    pair: Pair
    vehicles: list[int]
    reason: str


@dataclass(frozen=True)
class VirtualLink(MissionEvent):
    kind = EventKind.VIRTUAL_LINK
    pair: Pair
    reason: str


@dataclass(frozen=True)
class VehicleBack(MissionEvent):
    kind = EventKind.VEHICLE_BACK
    vehicle: int
    note: str


@dataclass(frozen=True)
class VehicleHeld(MissionEvent):
    kind = EventKind.VEHICLE_HELD
    vehicle: int
    reason: str


@dataclass(frozen=True)
class Failsafe(MissionEvent):
    kind = EventKind.FAILSAFE
    vehicle: int
    mode: str
    reason: str
    action: str  # the policy's: reengage, drop, abort
    statustext: str | None


@dataclass(frozen=True)
class Hold(MissionEvent):
    kind = EventKind.HOLD
    reason: str
    failed: list[str]  # the HOLD commands not acknowledged, one line each


@dataclass(frozen=True)
class Ready(MissionEvent):
    kind = EventKind.READY
    vehicles: list[int]


@dataclass(frozen=True)
class MissionPaused(MissionEvent):
    kind = EventKind.MISSION_PAUSED


@dataclass(frozen=True)
class MissionResumed(MissionEvent):
    kind = EventKind.MISSION_RESUMED
    paused_s: float


@dataclass(frozen=True)
class Landed(MissionEvent):
    kind = EventKind.LANDED
    vehicles: list[int]


@dataclass(frozen=True)
class StationStalled(MissionEvent):
    kind = EventKind.STATION_STALLED
    wall_s: float
    note: str


@dataclass(frozen=True)
class StationLate(MissionEvent):
    """The station fell behind its telemetry (gcs.station.lateness): the fleet holds until it
    has caught up. Ages in simulated s; wall_s the same lateness in wall seconds."""

    kind = EventKind.STATION_LATE
    age_s: float  # the freshest position the station has
    setpoint_life_s: float  # how long its last setpoint was in force
    wall_s: float
    note: str


@dataclass(frozen=True)
class FleetSilent(MissionEvent):
    kind = EventKind.FLEET_SILENT
    silent_wall_s: float


@dataclass(frozen=True)
class FleetHeard(MissionEvent):
    kind = EventKind.FLEET_HEARD
    silent_wall_s: float


@dataclass(frozen=True)
class DuplicateSysid(MissionEvent):
    kind = EventKind.DUPLICATE_SYSID
    vehicle: int
    kept: Address
    other: Address
    reason: str


@dataclass(frozen=True)
class OtherGroundStation(MissionEvent):
    """Another ground station heard on the links (reported once), or seen commanding the
    vehicles (reported once more); `action` is what the station does about it: reported,
    reengage (a vehicle it takes is taken back once), drop, abort."""

    kind = EventKind.OTHER_GROUND_STATION
    station: str  # the one line that names it
    network: int
    sysid: int
    compid: int
    addresses: list[Address]
    via: list[int]  # vehicles it was heard through
    commanded: list[int]  # vehicles it commanded
    commanding: bool
    action: str


@dataclass(frozen=True)
class RouteChanged(MissionEvent):
    kind = EventKind.ROUTE_CHANGED
    vehicle: int
    old: Address
    new: Address


@dataclass(frozen=True)
class FailsafeRecovered(MissionEvent):
    kind = EventKind.FAILSAFE_RECOVERED
    vehicle: int
    attempt: int


@dataclass(frozen=True)
class VehicleRejoined(MissionEvent):
    kind = EventKind.VEHICLE_REJOINED
    vehicle: int
    was: str  # why it had left
    note: str


@dataclass(frozen=True)
class CollisionReported(MissionEvent):
    kind = EventKind.COLLISION_REPORTED
    vehicles: list[int]
    distance_m: float
    reported_by: int


@dataclass(frozen=True)
class EndConfirmed(MissionEvent):
    kind = EventKind.END_CONFIRMED
    what: str  # HOLD or LAND
    confirmed: list[int]
    unconfirmed: list[int]


@dataclass(frozen=True)
class VerdictReached(MissionEvent):
    kind = EventKind.VERDICT
    outcome: str
    linked: bool
    final_ensemble: list[int]
    reasons: list[str]


def _kinds() -> dict[EventKind, type[MissionEvent]]:
    classes: dict[EventKind, type[MissionEvent]] = {}
    todo = list(MissionEvent.__subclasses__())
    while todo:
        cls = todo.pop()
        classes[cls.kind] = cls
        todo.extend(cls.__subclasses__())
    return classes


#: The class of each kind.
EVENT_CLASSES: dict[EventKind, type[MissionEvent]] = _kinds()


class EventFormatError(ValueError):
    """A JSON object that is no mission event (unknown kind, fields missing or extra)."""


def event_from_json(data: dict[str, Any]) -> MissionEvent:
    """The event of an events.jsonl line (or an MQTT event payload, `seq` left out)."""
    try:
        cls = EVENT_CLASSES[EventKind(data["event"])]
        t_s = float(data["t_s"])
    except (KeyError, ValueError, TypeError):
        raise EventFormatError(f"not a mission event: {str(data)[:80]}") from None
    names = [f.name for f in fields(cls) if f.name != "t_s"]
    extra = set(data) - {"t_s", "event", "seq", *names}
    optional = {f.name for f in fields(cls) if f.default is None}  # left out when None
    missing = [n for n in names if n not in data and n not in optional]
    if extra or missing or not math.isfinite(t_s):
        raise EventFormatError(f"{cls.kind.value}: fields {sorted(extra)} unexpected, "
                               f"{missing} missing")
    return cls(t_s, **{n: data[n] for n in names if n in data})
