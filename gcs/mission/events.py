"""Mission events: what happened, when (simulated seconds), as JSON-ready records.

Events are the mission's only output to the edges (events.jsonl, the terminal, MQTT): every
event is one `MissionEvent` with a kind and a flat dict of details.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any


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
    FLEET_SILENT = "fleet_silent"  # no mission vehicle heard at all: a link or fleet stall
    FLEET_HEARD = "fleet_heard"  # ... and heard again
    DUPLICATE_SYSID = "duplicate_sysid"  # a second source claims a mission vehicle's sysid
    ROUTE_CHANGED = "route_changed"  # a silent vehicle's sysid came back from a new address
    FAILSAFE_RECOVERED = "failsafe_recovered"  # re-engaged in OFFBOARD/GUIDED
    VEHICLE_REJOINED = "vehicle_rejoined"  # a lost vehicle back in the mission
    COLLISION_REPORTED = "collision_reported"  # a vehicle's own collision report
    END_CONFIRMED = "end_confirmed"  # HOLD/LAND acknowledged or seen in every heartbeat
    VERDICT = "verdict"  # the mission's last event: linked, partial or failed, and why


@dataclass(frozen=True)
class MissionEvent:
    t_s: float
    kind: EventKind
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"t_s": round(self.t_s, 6), "event": self.kind.value, **self.details}
