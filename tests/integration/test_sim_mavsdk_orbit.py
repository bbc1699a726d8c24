"""MAVSDK 4.x's Action.do_orbit (MAV_CMD_DO_ORBIT) against link-sim's PX4 personality: the
vehicle reports PX4's Orbit (POSCTL, which MAVSDK names Posctl) and circles the commanded
centre at the commanded radius; Hold ends it.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from mavsdk.asyncio.plugins.action import OrbitYawBehavior
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from tests.integration.test_sim_mavsdk import px4_airborne, until

pytestmark = [pytest.mark.integration, pytest.mark.asyncio]
M_PER_DEG = 111_200.0


async def test_do_orbit_circles_the_centre_in_orbit_mode() -> None:
    async with px4_airborne(speed=8.0) as (tel, act, sim):
        c = await tel.position()
        await act.do_orbit(6.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                           c.latitude_deg, c.longitude_deg, c.absolute_altitude_m + 2.0)
        assert await until(lambda: _mode_is(tel, FlightMode.POSCTL), 5, "Orbit (POSCTL)")

        async def distance() -> float:
            p = await tel.position()
            return math.hypot((p.latitude_deg - c.latitude_deg) * M_PER_DEG,
                              (p.longitude_deg - c.longitude_deg) * M_PER_DEG *
                              math.cos(math.radians(c.latitude_deg)))

        async def on_circle() -> bool:
            return abs(await distance() - 6.0) < 0.4

        await until(on_circle, 10, "on the 6 m circle")
        start = await tel.position()
        await until(lambda: _moved_along(tel, start, 4.0), 10, "circling")
        assert abs(await distance() - 6.0) < 0.5
        await act.hold()
        assert await until(lambda: _mode_is(tel, FlightMode.HOLD), 5, "Hold")
        sim.stop()


async def _mode_is(tel: TelemetryAsync, mode: FlightMode) -> bool:
    return bool(await tel.flight_mode() == mode)


async def _moved_along(tel: TelemetryAsync, start: Any, metres: float) -> bool:
    p = await tel.position()
    lat0, lon0 = start.latitude_deg, start.longitude_deg
    return math.hypot((p.latitude_deg - lat0) * M_PER_DEG,
                      (p.longitude_deg - lon0) * M_PER_DEG * math.cos(math.radians(lat0))) > metres
