"""The ArduCopter personality, sans I/O: mode numbers, GUIDED takeoff, all-or-nothing
type_mask rules, GUID_TIMEOUT, LAND disarm, C-cast parameter encoding."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
FAILED = mavlink.MAV_RESULT_FAILED
VEL_ONLY = 3527  # 0x0DC7
POS_ONLY = 3576
VEL_XY_POS_Z = 3555  # PX4 accepts it; ArduCopter drops every group


def make() -> LoopbackGcs:
    cfg = WorldConfig(personality=AutopilotKind.ARDUPILOT, channel_count=1)
    return LoopbackGcs(World(np.array([[0.0, 0.0]]), cfg, log=lambda _t: None))


def set_mode(g: LoopbackGcs, mode: CopterMode) -> int:
    return g.command(1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                     int(mode))


def guided_airborne(g: LoopbackGcs, alt: float = 5.0) -> None:
    assert set_mode(g, CopterMode.GUIDED) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == ACCEPTED
    g.run(alt / 2.5 + 3.0)


def test_heartbeat_is_arducopter_with_its_mode_numbers() -> None:
    g = make()
    g.run(1.0)
    hb = g.latest[(1, "HEARTBEAT")]
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == mavlink.COPTER_MODE_STABILIZE
    set_mode(g, CopterMode.GUIDED)
    g.run(1.0)
    assert g.latest[(1, "HEARTBEAT")].custom_mode == 4


def test_takeoff_only_in_guided_after_arming() -> None:
    g = make()
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == FAILED
    set_mode(g, CopterMode.GUIDED)
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == FAILED
    g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == ACCEPTED
    g.run(5.0)
    assert g.latest[(1, "LOCAL_POSITION_NED")].z == pytest.approx(-5.0, abs=0.15)
    assert g.autopilot(1).mode is CopterMode.GUIDED


def test_cannot_arm_in_land_or_rtl() -> None:
    g = make()
    set_mode(g, CopterMode.LAND)
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == FAILED
    assert any("not armable" in t for t in g.statustexts(1))


def test_velocity_mask_flies_and_guid_timeout_stops() -> None:
    g = make()
    guided_airborne(g)
    g.run(4.0, each_tick=lambda: g.setpoint(1, VEL_ONLY, vel=(2.0, 0.0, 0.0)))
    assert g.latest[(1, "LOCAL_POSITION_NED")].vx == pytest.approx(2.0, abs=0.1)
    g.run(2.5)  # within GUID_TIMEOUT = 3 s: still flying
    assert g.latest[(1, "LOCAL_POSITION_NED")].vx == pytest.approx(2.0, abs=0.1)
    g.run(6.0)
    assert abs(g.latest[(1, "LOCAL_POSITION_NED")].vx) < 0.1
    assert g.autopilot(1).mode is CopterMode.GUIDED


def test_mixed_mask_is_all_or_nothing_and_stops_the_vehicle() -> None:
    g = make()
    guided_airborne(g)
    g.run(4.0, each_tick=lambda: g.setpoint(1, VEL_ONLY, vel=(2.0, 0.0, 0.0)))
    g.run(6.0, each_tick=lambda: g.setpoint(1, VEL_XY_POS_Z, pos=(0, 0, -5), vel=(2.0, 0, 0)))
    assert abs(g.latest[(1, "LOCAL_POSITION_NED")].vx) < 0.1
    assert g.autopilot(1).setpoint_rejects > 0


def test_position_target_is_reached() -> None:
    g = make()
    guided_airborne(g)
    g.setpoint(1, POS_ONLY, pos=(5.0, 5.0, -6.0))
    g.run(15.0)  # position targets do not time out
    lp = g.latest[(1, "LOCAL_POSITION_NED")]
    assert (lp.x, lp.y, lp.z) == (pytest.approx(5.0, abs=0.1), pytest.approx(5.0, abs=0.1),
                                  pytest.approx(-6.0, abs=0.1))


def test_setpoints_outside_guided_are_ignored() -> None:
    g = make()
    g.setpoint(1, VEL_ONLY, vel=(1.0, 0.0, 0.0))
    assert g.autopilot(1).setpoint is None


def test_land_mode_disarms_at_touchdown() -> None:
    g = make()
    guided_airborne(g, alt=3.0)
    assert set_mode(g, CopterMode.LAND) == ACCEPTED
    g.run(3.0 / 0.5 + 3.0)
    assert not g.autopilot(1).armed


def test_params_are_c_cast() -> None:
    g = make()
    g.send(1, mavlink.MAVLink_param_request_read_message(1, 1, b"SYSID_THISMAV", -1))
    pv = g.latest[(1, "PARAM_VALUE")]
    assert pv.param_value == 1.0 and pv.param_type == mavlink.MAV_PARAM_TYPE_INT16
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"GUID_TIMEOUT", 1.0,
                                                mavlink.MAV_PARAM_TYPE_REAL32))
    assert g.autopilot(1).params.get("GUID_TIMEOUT") == 1.0
