"""MAVSDK 4.x's mission, mission_raw and geofence plugins against link-sim (PX4 personality):
upload, download and clear of the mission, fence and rally lists over UDP; a mission flown to
its end and the return after it; a QGroundControl plan imported and uploaded.

As in test_sim_mavsdk.py, MAVSDK listens on its own port (bound first) and the fleet's API link
sends there. The transfers alone run at --speed 1, as PX4 SITL does: the vehicle's protocol
timers are simulated (PX4's 250 ms item retry), and at 5x its 50 ms of wall time were, on a
loaded machine, shorter than MAVSDK's reply. It then sent the item twice, the vehicle acked the
second copy too (PX4 acks a repeated last item: its ACK may have been lost), and MAVSDK, which
does not look at an ACK's mission type, took that ACK for its next upload (PROTOCOL_ERROR).
"""

from __future__ import annotations

import json

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import (
    Circle,
    FenceType,
    GeofenceAsync,
    GeofenceData,
    Point,
    Polygon,
)
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionPlan
from mavsdk.asyncio.plugins.mission import MissionItem as PlanItem
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from tests.integration.sim_fixtures import SimProcess
from tests.integration.test_sim_mavsdk import listen_udp, mavsdk, until

pytestmark = [pytest.mark.integration, pytest.mark.asyncio]

LAT, LON = 47.397742, 8.545594
REL_INT = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAV_WAYPOINT, RALLY_POINT = 16, 5100


def raw_waypoint(seq: int, north_m: float, alt_m: float) -> MissionItem:
    lat = LAT + north_m / 111_200.0
    return MissionItem(seq, REL_INT, NAV_WAYPOINT, int(seq == 0), 1, 0.0, 2.0, 0.0,
                       float("nan"), round(lat * 1e7), round(LON * 1e7), alt_m, 0)


async def test_mission_fence_and_rally_round_trip_through_mavsdk() -> None:
    async with mavsdk() as m:
        port = await listen_udp(m)
        with SimProcess("--speed", "1", count=1, api_base=port) as sim:
            system = await m.first_autopilot(timeout_s=10)
            assert system is not None
            raw, fence = MissionRawAsync(system), GeofenceAsync(system)

            items = [raw_waypoint(k, 15.0 * k, 10.0 + k) for k in range(3)]
            await raw.upload_mission(items)
            back = await raw.download_mission()
            assert [(i.seq, i.command, i.x, i.y, i.z) for i in back] == [
                (i.seq, i.command, i.x, i.y, i.z) for i in items]

            square = [Point(LAT + dn, LON + de) for dn, de in
                      ((0.001, 0.001), (0.001, -0.001), (-0.001, -0.001), (-0.001, 0.001))]
            data = GeofenceData(
                polygons=[Polygon(square, FenceType.INCLUSION)],
                circles=[Circle(Point(LAT + 0.0005, LON), 20.0, FenceType.EXCLUSION)],
            )
            await fence.upload_geofence(data)
            got = await fence.download_geofence()
            assert len(got.polygons) == 1 and len(got.polygons[0].points) == 4
            assert got.polygons[0].fence_type == FenceType.INCLUSION
            assert got.circles[0].radius == pytest.approx(20.0)
            assert got.circles[0].point.latitude_deg == pytest.approx(LAT + 0.0005, abs=1e-7)

            rally = MissionItem(0, 5, RALLY_POINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                                round(LAT * 1e7), round((LON + 0.001) * 1e7), 30.0, 2)
            await raw.upload_rally_points([rally])
            assert [r.command for r in await raw.download_rallypoints()] == [RALLY_POINT]

            await raw.clear_mission()

            async def emptied() -> bool:
                return not await raw.download_mission()

            await until(emptied, 5, "mission cleared")
            await fence.clear_geofence()
            assert (await fence.download_geofence()).polygons == []
            sim.stop()


async def test_a_mission_flown_to_its_end_then_the_return_mavsdk_appends() -> None:
    async with mavsdk() as m:
        port = await listen_udp(m)
        with SimProcess("--speed", "8", count=1, api_base=port) as sim:
            system = await m.first_autopilot(timeout_s=10)
            assert system is not None
            mission, act, tel = MissionAsync(system), ActionAsync(system), TelemetryAsync(system)
            await until(tel.health_all_ok, 10, "health")
            here = await tel.position()  # the fleet's seeded layout put it somewhere
            legs = [PlanItem(here.latitude_deg + dn / 111_200.0, here.longitude_deg, 6.0, 5.0,
                             False, acceptance_radius_m=1.5) for dn in (6.0, 14.0, 24.0)]
            await mission.set_return_to_launch_after_mission(True)
            await mission.upload_mission(MissionPlan(legs))
            await act.arm()
            await mission.start_mission()
            currents: set[int] = set()

            async def finished() -> bool:
                progress = await mission.mission_progress()
                currents.add(progress.current)
                return bool(await mission.is_mission_finished())

            await until(finished, 20, "the mission finished")
            assert {0, 1, 2} <= currents
            assert await until(lambda: _in_return(tel), 5, "Return after the mission")
            lat = (await tel.position()).latitude_deg  # still climbing over the last waypoint
            assert abs(lat - legs[-1].latitude_deg) * 111_200.0 < 3.0
            sim.stop()


async def _in_return(tel: TelemetryAsync) -> bool:
    return bool(await tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH)


def qgc_plan() -> str:
    item = {"type": "SimpleItem", "command": NAV_WAYPOINT, "frame": 3, "autoContinue": True,
            "doJumpId": 1, "params": [0, 0, 0, None, LAT + 0.0002, LON, 12]}
    return json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 5,
                    "hoverSpeed": 5, "plannedHomePosition": [LAT, LON, 488], "items": [item]},
        "geoFence": {"version": 2, "polygons": [], "circles": [
            {"circle": {"center": [LAT, LON], "radius": 100}, "inclusion": True,
             "version": 1}]},
        "rallyPoints": {"version": 2, "points": [[LAT, LON + 0.0005, 20]]},
    })


async def test_an_imported_qgroundcontrol_plan_uploads_all_three_lists() -> None:
    async with mavsdk() as m:
        port = await listen_udp(m)
        with SimProcess("--speed", "1", count=1, api_base=port) as sim:
            system = await m.first_autopilot(timeout_s=10)
            assert system is not None
            raw = MissionRawAsync(system)
            data = await raw.import_qgroundcontrol_mission_from_string(qgc_plan())
            await raw.upload_mission(data.mission_items)
            await raw.upload_geofence(data.geofence_items)
            await raw.upload_rally_points(data.rally_items)
            assert [i.z for i in await raw.download_mission()] == [12.0]
            fence = await raw.download_geofence()
            assert [(i.command, i.param1) for i in fence] == [(5003, 100.0)]
            assert len(await raw.download_rallypoints()) == 1
            sim.stop()
