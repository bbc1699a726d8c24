"""What the transport and the vehicles report mid-mission, beside the telemetry: a second source
claiming a mission vehicle's sysid (DUPLICATE_SYSID), a silent vehicle's sysid heard from a new
address (ROUTE_CHANGED), and a vehicle's own collision report (link-sim's STATUSTEXT
"Collision with vehicle N at D m": COLLISION_REPORTED, unless the two were meant to meet).

The station calls these from its receive path (`Station.table.on_statustext`,
`Station.transport.on_conflict`, `on_route_change`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

from gcs.mavlink.transport import Address, VehicleKey
from gcs.mission import MissionEvent
from gcs.mission.events import CollisionReported, DuplicateSysid, RouteChanged
from gcs.station.latches import LatchCoordinator
from gcs.station.operator import StationState
from gcs.station.preflight import conflict_text
from gcs.station.station import Station
from gcs.station.supervisor import FleetSupervisor
from gcs.station.vehicles import VehicleTrack

#: A vehicle's own collision report (link-sim's STATUSTEXT).
COLLISION_TEXT = re.compile(r"Collision with vehicle (\d+) at ([0-9.]+) m")
#: Two reports of one pair within this many simulated seconds are one collision.
COLLISION_DEDUP_S = 1.0
#: Before the vehicles fly offboard a duplicate sysid fails the mission instead
#: (gcs.station.preflight.refuse_conflicts).
_REFUSING = (StationState.CONNECTING, StationState.PREFLIGHT, StationState.READY,
             StationState.TAKING_OFF)


class Sightings:
    """The mission's reports from the transport and the vehicles; counts the collisions the
    vehicles reported and their contacts meant to happen (docking)."""

    def __init__(self, station: Station, mission: FleetSupervisor,
                 record: Callable[[MissionEvent], None]) -> None:
        self.station = station
        self.mission = mission
        self.record = record
        #: The latches, from the first phase on (their pairs are meant to meet).
        self.latching: LatchCoordinator | None = None
        self.collisions_reported = 0
        #: Each collision the vehicles reported (vehicles, distance_m, t_s), for the verdict.
        self.reported: list[dict[str, Any]] = []
        self.docking_contacts = 0  # reported contacts between vehicles meant to meet
        self._collision_seen_s: dict[tuple[int, int], float] = {}

    def _now(self) -> float:
        return self.station.clock.now_s()

    def _in_fleet(self, key: VehicleKey) -> bool:
        return any(t.key == key for t in self.mission.fleet)

    def on_conflict(self, key: VehicleKey, kept: Address, other: Address) -> None:
        if self._in_fleet(key) and self.mission.state not in _REFUSING:
            text = conflict_text(self.station, key, kept, other)
            self.record(DuplicateSysid(self._now(), vehicle=VehicleKey(*key).vehicle_id,
                                       kept=list(kept), other=list(other), reason=text))

    def on_route_change(self, key: VehicleKey, old: Address, new: Address) -> None:
        if self._in_fleet(key):
            self.record(RouteChanged(self._now(), vehicle=VehicleKey(*key).vehicle_id,
                                     old=list(old), new=list(new)))

    def on_statustext(self, t: VehicleTrack, text: str) -> None:
        """A vehicle's own collision report counts, beside the station's estimate."""
        m = COLLISION_TEXT.search(text)
        if m is None or t not in self.mission.fleet:
            return
        other = VehicleKey(t.key.network, int(m.group(1))).vehicle_id
        pair = (min(t.vehicle_id, other), max(t.vehicle_id, other))
        now = self._now()
        new = now - self._collision_seen_s.get(pair, -math.inf) > COLLISION_DEDUP_S
        self._collision_seen_s[pair] = now
        if not new:
            return
        if self._meant_to_meet(*pair):
            self.docking_contacts += 1
            return
        self.collisions_reported += 1
        self.reported.append({"vehicles": list(pair), "distance_m": float(m.group(2)),
                              "t_s": round(now, 3)})
        self.record(CollisionReported(self._now(), vehicles=list(pair),
                                      distance_m=float(m.group(2)), reported_by=t.vehicle_id))

    def _meant_to_meet(self, a: int, b: int) -> bool:
        """Two vehicles whose contact is the link itself, as the station's own count has it
        (mates are meant to meet): the members the latch is sent to, members of one agent,
        or members of two agents mated in the current phase (two merging ensembles: the
        paper's linked pair becomes one vehicle). Contacts of anyone else are collisions."""
        latching = self.latching
        if latching is not None and frozenset((a, b)) in latching.docking:
            return True
        ctrl = self.mission.controller
        if ctrl is None:
            return False
        plan = ctrl.plan
        agent_of = {v: k for k, agent in enumerate(plan.agents) for v in agent}
        ka, kb = agent_of.get(a), agent_of.get(b)
        if ka is None or kb is None:
            return False  # a vehicle out of the mission is nobody's mate
        return ka == kb or (plan.phase is not None and plan.phase.mates[ka] == kb)
