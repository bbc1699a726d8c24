"""`Sightings`: the transport's duplicate sysids and route changes, and the vehicles' own
collision reports (STATUSTEXT "Collision with vehicle N at D m"), over a fake station and
mission; the mates of the plan are a real `LinkingController`'s."""

from __future__ import annotations

from types import SimpleNamespace
from typing import cast

import numpy as np

from gcs.guidance import GuidanceParams
from gcs.mavlink.transport import VehicleKey
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.events import CollisionReported, DuplicateSysid, RouteChanged
from gcs.station.latches import LatchCoordinator
from gcs.station.operator import StationState
from gcs.station.sightings import COLLISION_DEDUP_S, Sightings
from gcs.station.station import Station
from gcs.station.supervisor import FleetSupervisor
from gcs.station.vehicles import VehicleTrack

KEPT, OTHER = ("127.0.0.1", 5001), ("127.0.0.1", 5003)


class Clock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def now_s(self) -> float:
        return self.t_s


class Run:
    """Vehicles 1-4 on network 0 and vehicle 1 of network 1 (id 1001), the mission flying
    1-4; its first phase mates (1) with (2) and (3) with (4)."""

    def __init__(self, state: StationState = StationState.LINKING) -> None:
        self.clock = Clock()
        self.station = SimpleNamespace(clock=self.clock,
                                       name=lambda k: f"vehicle sysid {k.sysid}")
        self.tracks = {VehicleKey(n, s).vehicle_id: VehicleTrack(VehicleKey(n, s),
                                                                 VehicleKey(n, s).vehicle_id)
                       for n, s in ((0, 1), (0, 2), (0, 3), (0, 4), (1, 1))}
        self.controller = LinkingController([1, 2, 3, 4], GuidanceParams())
        self.mission = SimpleNamespace(fleet=list(self.tracks.values()), state=state,
                                       controller=self.controller)
        self.events: list[MissionEvent] = []
        self.sightings = Sightings(cast(Station, self.station),
                                   cast(FleetSupervisor, self.mission), self.events.append)

    def first_phase(self) -> None:
        phase = self.controller.plan.start_phase(
            np.array([[0.0, 0.0], [1.0, 0.0], [20.0, 0.0], [21.0, 0.0]]))
        assert phase.pairs == ((0, 1), (2, 3))

    def report(self, by: int, text: str, at_s: float) -> None:
        self.clock.t_s = at_s
        self.sightings.on_statustext(self.tracks[by], text)

    def collisions(self) -> list[MissionEvent]:
        return [e for e in self.events if isinstance(e, CollisionReported)]


def test_a_reported_collision_between_non_mates_is_counted_with_its_pair_and_distance() -> None:
    run = Run()
    run.first_phase()
    run.report(3, "Collision with vehicle 2 at 0.25 m", 12.3456)
    assert run.sightings.collisions_reported == 1 and run.sightings.docking_contacts == 0
    assert run.sightings.reported == [{"vehicles": [2, 3], "distance_m": 0.25,
                                       "t_s": 12.346}]
    assert run.collisions() == [CollisionReported(12.3456, vehicles=[2, 3], distance_m=0.25,
                                                  reported_by=3)]


def test_reports_of_one_pair_within_a_second_are_one_collision() -> None:
    run = Run()
    run.first_phase()
    run.report(2, "Collision with vehicle 3 at 0.2 m", 10.0)
    run.report(3, "Collision with vehicle 2 at 0.2 m", 10.5)  # the other side of it
    run.report(2, "Collision with vehicle 3 at 0.1 m", 10.5 + COLLISION_DEDUP_S)
    assert run.sightings.collisions_reported == 1
    run.report(2, "Collision with vehicle 3 at 0.1 m", 13.0)  # a new contact
    run.report(1, "Collision with vehicle 4 at 0.2 m", 13.0)  # another pair
    assert run.sightings.collisions_reported == 3
    assert [e.vehicles for e in run.collisions()] == [[2, 3], [2, 3], [1, 4]]


def test_mates_of_the_current_phase_meeting_are_docking_not_collision() -> None:
    run = Run()
    run.first_phase()
    run.report(1, "Collision with vehicle 2 at 0.04 m", 5.0)
    run.report(4, "Collision with vehicle 3 at 0.04 m", 5.0)
    run.report(2, "Collision with vehicle 1 at 0.03 m", 5.5)  # the same contact
    assert run.sightings.docking_contacts == 2
    assert run.sightings.collisions_reported == 0 and run.events == []


def test_members_of_one_agent_touching_are_docking() -> None:
    run = Run()
    run.first_phase()
    plan = run.controller.plan
    plan.mark_linked((0, 1))
    plan.mark_linked((2, 3))
    assert plan.finish_phase() == [(1, 2), (3, 4)]
    run.report(1, "Collision with vehicle 2 at 0.1 m", 30.0)
    assert run.sightings.docking_contacts == 1
    run.report(2, "Collision with vehicle 3 at 0.1 m", 30.0)  # two agents, not mated (yet)
    assert run.sightings.collisions_reported == 1


def test_the_members_the_latch_went_to_are_meant_to_meet() -> None:
    run = Run()
    run.first_phase()
    run.sightings.latching = cast(LatchCoordinator,
                                  SimpleNamespace(docking={frozenset((2, 3))}))
    run.report(3, "Collision with vehicle 2 at 0.05 m", 8.0)
    assert run.sightings.docking_contacts == 1 and run.sightings.collisions_reported == 0


def test_before_any_plan_or_with_a_vehicle_out_of_the_mission_it_is_a_collision() -> None:
    run = Run()
    run.mission.controller = None
    run.report(1, "Collision with vehicle 2 at 0.1 m", 1.0)
    assert run.sightings.collisions_reported == 1
    run.mission.controller = run.controller
    run.first_phase()
    run.report(1, "Collision with vehicle 9 at 0.1 m", 2.0)  # nobody's mate
    assert run.sightings.collisions_reported == 2


def test_the_other_vehicle_is_on_the_reporters_network() -> None:
    run = Run()
    run.first_phase()
    run.report(1001, "PreArm: Collision with vehicle 2 at 0.3 m", 3.0)
    assert [e.vehicles for e in run.collisions()] == [[1001, 1002]]


def test_other_texts_and_vehicles_out_of_the_fleet_are_not_collisions() -> None:
    run = Run()
    run.first_phase()
    run.report(1, "Collision avoidance enabled", 1.0)
    stranger = VehicleTrack(VehicleKey(0, 7), 7)
    run.sightings.on_statustext(stranger, "Collision with vehicle 1 at 0.1 m")
    assert run.sightings.collisions_reported == 0 and run.sightings.docking_contacts == 0


def test_a_duplicate_sysid_in_flight_is_reported_naming_both_sources() -> None:
    run = Run(StationState.LINKING)
    run.clock.t_s = 42.0
    run.sightings.on_conflict(VehicleKey(0, 2), KEPT, OTHER)
    [event] = run.events
    assert isinstance(event, DuplicateSysid)
    assert (event.t_s, event.vehicle, event.kept, event.other) == (42.0, 2, list(KEPT),
                                                                   list(OTHER))
    assert event.reason.startswith("two sources claim vehicle sysid 2: 127.0.0.1:5001 (kept) "
                                   "and 127.0.0.1:5003")


def test_a_duplicate_sysid_before_offboard_or_of_a_stranger_is_not_reported_here() -> None:
    for state in (StationState.CONNECTING, StationState.PREFLIGHT, StationState.READY,
                  StationState.TAKING_OFF):
        run = Run(state)  # preflight refuses it instead
        run.sightings.on_conflict(VehicleKey(0, 2), KEPT, OTHER)
        assert run.events == [], state
    run = Run(StationState.PAUSED)
    run.sightings.on_conflict(VehicleKey(0, 9), KEPT, OTHER)
    assert run.events == []
    run.sightings.on_conflict(VehicleKey(1, 1), KEPT, OTHER)
    assert [e.vehicle for e in run.events if isinstance(e, DuplicateSysid)] == [1001]


def test_a_route_change_of_a_mission_vehicle_is_reported() -> None:
    run = Run()
    run.clock.t_s = 7.0
    run.sightings.on_route_change(VehicleKey(0, 9), KEPT, OTHER)  # not ours
    run.sightings.on_route_change(VehicleKey(0, 4), KEPT, OTHER)
    assert run.events == [RouteChanged(7.0, vehicle=4, old=list(KEPT), new=list(OTHER))]
