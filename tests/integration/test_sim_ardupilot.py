"""The ArduCopter personality over real UDP: HEARTBEAT only until asked for streams, the EKF
ready some simulated seconds after boot (fix 6, 10 satellites, the pre-arm bit), then GUIDED,
arm, NAV_TAKEOFF (relative altitude), velocity with mask 3527, GUID_TIMEOUT stop, LAND and
disarm."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.sim_fixtures import sim_and_gcs

pytestmark = pytest.mark.integration
GUIDED, LAND = mavlink.COPTER_MODE_GUIDED, mavlink.COPTER_MODE_LAND


def test_ardupilot_guided_flow() -> None:
    with sim_and_gcs("--speed", "10", "--autopilot", "ardupilot") as (sim, g):
        assert "ArduCopter" in sim.ready_line
        hb = g.wait_msg(1, "HEARTBEAT")
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        deadline = time.monotonic() + 0.5  # 5 s simulated: HEARTBEAT only (and the LATCH)
        while time.monotonic() < deadline:
            g.pump()
        assert {kind for _s, kind in g.latest} <= {"HEARTBEAT", "NAMED_VALUE_INT", "STATUSTEXT"}
        g.request_streams(1, 10)
        gps = g.wait_msg(1, "GPS_RAW_INT", lambda m: m.fix_type == 6, 10)
        assert gps.satellites_visible == 10
        g.wait_msg(1, "SYS_STATUS", lambda m: m.onboard_control_sensors_health
                   & mavlink.MAV_SYS_STATUS_PREARM_CHECK, 10)
        assert any(t == "EKF3 IMU0 is using GPS" for _s, t in g.statustexts)
        assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == (
            mavlink.MAV_RESULT_FAILED)
        mode_flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert g.command(1, mavlink.MAV_CMD_DO_SET_MODE, mode_flag, GUIDED) == 0
        assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == 0
        g.wait_msg(1, "LOCAL_POSITION_NED", lambda m: m.z < -4.85, 30)
        g.fly_until([1], lambda s: g.setpoint(s, 3527, vel=(2.0, 0.0, 0.0)),
                    lambda: abs(g.local(1).vx - 2.0) < 0.1, 20, "2 m/s in GUIDED")
        t_last = g.sim_time_s(1)
        g.wait_msg(1, "LOCAL_POSITION_NED", lambda m: abs(m.vx) < 0.05, 30)
        assert g.sim_time_s(1) - t_last >= 3.0  # GUID_TIMEOUT before it stops
        assert g.latest[(1, "HEARTBEAT")].custom_mode == GUIDED
        assert g.command(1, mavlink.MAV_CMD_DO_SET_MODE, mode_flag, LAND) == 0
        g.wait_msg(1, "HEARTBEAT",
                   lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 40)
        sim.stop()
