"""MAVSDK 4.x's offboard attitude control (Offboard.set_attitude, as in MAVSDK-Python's
offboard_attitude example) against link-sim's PX4 personality: offboard starts on the
attitude stream, the vehicle tilts as asked and climbs with thrust above hover; stop is Hold.

--speed 5: MAVSDK streams at 20 Hz wall-clock, 4 Hz simulated, above PX4's 2 Hz.
"""

from __future__ import annotations

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from tests.integration.sim_fixtures import SimProcess
from tests.integration.test_sim_mavsdk import listen_udp, mavsdk, until

pytestmark = [pytest.mark.integration, pytest.mark.asyncio]


async def test_offboard_attitude_starts_tilts_and_climbs() -> None:
    async with mavsdk() as m:
        port = await listen_udp(m)
        with SimProcess("--speed", "5", count=1, api_base=port) as sim:
            system = await m.first_autopilot(timeout_s=10)
            assert system is not None
            tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            await until(tel.health_all_ok, 10, "health")
            await act.arm()  # the example arms on the ground, in Hold
            await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))
            await off.start()  # raised OffboardError COMMAND_DENIED before
            assert await until(lambda: _mode_is(tel, FlightMode.OFFBOARD), 5, "OFFBOARD")
            await off.set_attitude(Attitude(5.0, 0.0, 0.0, 0.6))  # roll 5 degrees, 60 %

            async def tilted_and_climbing() -> bool:
                roll = (await tel.attitude_euler()).roll_deg
                up = (await tel.position()).relative_altitude_m
                return abs(roll - 5.0) < 0.8 and up > 3.0

            await until(tilted_and_climbing, 10, "roll 5 degrees and climbing")
            await off.set_attitude(Attitude(0.0, -5.0, 0.0, 0.5))  # nose down, hover thrust

            async def pitched() -> bool:
                a = await tel.attitude_euler()
                return abs(a.pitch_deg + 5.0) < 0.8 and abs(a.roll_deg) < 0.8

            await until(pitched, 5, "pitch -5 degrees")

            async def northwards() -> bool:
                return (await tel.velocity_ned()).north_m_s > 0.5

            await until(northwards, 5, "flying north, nose down")
            await off.stop()
            assert await until(lambda: _mode_is(tel, FlightMode.HOLD), 5, "Hold")
            sim.stop()


async def _mode_is(tel: TelemetryAsync, mode: FlightMode) -> bool:
    return bool(await tel.flight_mode() == mode)
