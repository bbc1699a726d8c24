"""MAVSDK 4.x's failure plugin against link-sim's PX4 personality, as MAVSDK-Python's
failure_injection example uses it: SYS_FAILURE_EN set with set_param_int (it timed out: no
such parameter), failure.inject(GPS, OFF) in flight, the position failsafe landing the vehicle;
battery OFF read back as 0 %. And the MAVLink signal cut, seen by a pymavlink ground station
as the vehicle's silence, with PX4's NAV_DLL_ACT failsafe.

--speed 5 for MAVSDK (its timing is wall-clock); the pymavlink test runs at 10x.
"""

from __future__ import annotations

import struct
import time

import pytest
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.failure import FailureAsync, FailureError, FailureResult
from mavsdk.asyncio.plugins.failure import FailureType as Type
from mavsdk.asyncio.plugins.failure import FailureUnit as Unit
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FixType, FlightMode, TelemetryAsync
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.sim_fixtures import Gcs, SimProcess, px4_airborne, sim_and_gcs
from tests.integration.test_sim_mavsdk import listen_udp, mavsdk, until

pytestmark = [pytest.mark.integration]


@pytest.mark.asyncio
async def test_mavsdk_injects_gps_and_battery_failures_once_enabled() -> None:
    async with mavsdk() as m:
        port = await listen_udp(m)
        with SimProcess("--speed", "5", count=1, api_base=port) as sim:
            system = await m.first_autopilot(timeout_s=10)
            assert system is not None
            tel, act, param = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
            await until(tel.health_all_ok, 10, "health")
            # SYS_FAILURE_EN = 0 (PX4's default): the vehicle answers DENIED, or MAVSDK, which
            # reads the parameter when the plugin starts, refuses by itself (DISABLED)
            with pytest.raises(FailureError) as refused:
                await FailureAsync(system).inject(Unit.SENSOR_GPS, Type.OFF, 0)
            assert refused.value.result in (FailureResult.DISABLED, FailureResult.DENIED)
            await param.set_param_int("SYS_FAILURE_EN", 1)  # TIMEOUT before: no such param
            assert await param.get_param_int("SYS_FAILURE_EN") == 1
            failure = FailureAsync(system)
            await act.arm()
            await act.takeoff()

            async def up() -> bool:
                return (await tel.position()).relative_altitude_m > 2.3

            await until(up, 10, "takeoff altitude")
            await failure.inject(Unit.SENSOR_GPS, Type.OFF, 0)

            async def no_gps() -> bool:
                gps = await tel.gps_info()
                health = await tel.health()
                return gps.fix_type == FixType.NO_GPS and not health.is_global_position_ok

            await until(no_gps, 5, "no GPS fix, no global position")
            # EKF2_NOAID_TOUT (5 s simulated) later the position failsafe descends (Land)
            assert await until(lambda: _mode_is(tel, FlightMode.LAND), 5, "Descend (Land)")

            async def disarmed() -> bool:
                return not await tel.armed()

            await until(disarmed, 15, "landed and disarmed")
            await failure.inject(Unit.SENSOR_GPS, Type.OK, 0)
            await failure.inject(Unit.SYSTEM_BATTERY, Type.OFF, 0)

            async def empty() -> bool:
                return (await tel.battery()).remaining_percent < 1.0

            await until(empty, 5, "battery empty")
            with pytest.raises(FailureError) as unsupported:
                await failure.inject(Unit.SENSOR_GYRO, Type.OFF, 0)
            assert unsupported.value.result == FailureResult.UNSUPPORTED
            sim.stop()


async def _mode_is(tel: TelemetryAsync, mode: FlightMode) -> bool:
    return bool(await tel.flight_mode() == mode)


def _set_int(g: Gcs, name: str, value: int) -> None:
    g.send(1, mavlink.MAVLink_param_set_message(
        1, 1, name.encode(), struct.unpack("<f", struct.pack("<i", value))[0],
        mavlink.MAV_PARAM_TYPE_INT32))
    g.wait_msg(1, "PARAM_VALUE", lambda m: m.param_id == name, 5)


def _gcs_heartbeat(g: Gcs) -> None:
    g.send(1, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS,
                                                mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))


def _pump_with_heartbeats(g: Gcs, wall_s: float) -> None:
    """Receive for wall_s, sending the station's HEARTBEAT every 0.1 s (1 s simulated)."""
    deadline = time.monotonic() + wall_s
    next_beat = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_beat:
            _gcs_heartbeat(g)
            next_beat = time.monotonic() + 0.1
        g.pump()


def test_mavlink_signal_cut_silences_the_vehicle_and_nav_dll_act_lands() -> None:
    """pymavlink: the cut vehicle goes silent (a station's link-loss case) and hears nothing;
    with NAV_DLL_ACT = 3 it lands by itself COM_DL_LOSS_T after the last GCS HEARTBEAT it
    heard; OK brings the link back ("GCS connection regained")."""
    with sim_and_gcs("--speed", "10") as (_sim, g):
        _gcs_heartbeat(g)
        _set_int(g, "SYS_FAILURE_EN", 1)
        _set_int(g, "NAV_DLL_ACT", 3)
        px4_airborne(g, 1)
        cut = (mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL)
        assert g.command(1, *cut, mavlink.FAILURE_TYPE_OFF, 0) == mavlink.MAV_RESULT_ACCEPTED
        _pump_with_heartbeats(g, 0.2)  # what was on its way
        g.latest.clear()
        g.statustexts.clear()
        # 3 s wall, 30 s simulated at 10x (a slow machine has margin: 10 s are needed)
        _pump_with_heartbeats(g, 3.0)
        assert not g.latest  # nothing at all arrived
        assert g.command(1, *cut, mavlink.FAILURE_TYPE_OK, 0) == mavlink.MAV_RESULT_ACCEPTED
        hb = g.wait_msg(1, "HEARTBEAT", timeout=5)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # landed, disarmed
        assert hb.custom_mode == (4 << 16) | (6 << 24)  # PX4 AUTO / LAND
        _pump_with_heartbeats(g, 0.5)  # the vehicle hears the station again
        assert "GCS connection regained" in [t for _s, t in g.statustexts]
