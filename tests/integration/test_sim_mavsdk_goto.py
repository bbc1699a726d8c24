"""MAVSDK 4.x's Action.goto_location (MAV_CMD_DO_REPOSITION) against link-sim's PX4 personality:
taken off, sent to a place 25 m away and 4 m higher, the vehicle flies there in Hold and stays.
"""

from __future__ import annotations

import math

import pytest
from mavsdk.asyncio.plugins.telemetry import FlightMode

from tests.integration.test_sim_mavsdk import px4_airborne, until

pytestmark = [pytest.mark.integration, pytest.mark.asyncio]
M_PER_DEG = 111_200.0


async def test_goto_location_flies_there_and_holds() -> None:
    async with px4_airborne(speed=8.0) as (tel, act, sim):
        here = await tel.position()
        lat = here.latitude_deg + 25.0 / M_PER_DEG
        alt = here.absolute_altitude_m + 4.0
        await act.goto_location(lat, here.longitude_deg, alt, float("nan"))

        async def there() -> bool:
            p = await tel.position()
            dist = math.hypot((p.latitude_deg - lat) * M_PER_DEG,
                              (p.longitude_deg - here.longitude_deg) * M_PER_DEG *
                              math.cos(math.radians(lat)))
            return dist < 0.5 and abs(p.absolute_altitude_m - alt) < 0.3

        await until(there, 10, "at the goto location")
        assert await tel.flight_mode() == FlightMode.HOLD
        sim.stop()
