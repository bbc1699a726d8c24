"""MAVSDK 4.x's mission, mission_raw and geofence plugins against link-sim (PX4 personality):
upload, download and clear of the mission, fence and rally lists over UDP.

As in test_sim_mavsdk.py, MAVSDK listens on its own port (bound first) and the fleet's API link
sends there; --speed 5 keeps the vehicle's protocol timers (250 ms retries, simulated) well
above MAVSDK's wall-clock replies.
"""

from __future__ import annotations

import pytest
from mavsdk.asyncio.plugins.geofence import (
    Circle,
    FenceType,
    GeofenceAsync,
    GeofenceData,
    Point,
    Polygon,
)
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync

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
        with SimProcess("--speed", "5", count=1, api_base=port) as sim:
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
