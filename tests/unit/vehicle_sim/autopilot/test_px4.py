"""The PX4 personality, sans I/O: arming, takeoff, offboard, failsafes, params, streams.

Grouped by the MAVLink protocol's parts; driven through the real message path in memory
(vehicle_sim.loopback), on simulated time only.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import PX4Mode
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
VEL_YAW = 2503  # MAVSDK's velocity + yaw
VEL_XY_POS_Z = 3555
OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO


def make(n: int = 1, **cfg: object) -> LoopbackGcs:
    start = np.array([[10.0 * k, 0.0] for k in range(n)])
    return LoopbackGcs(World(start, WorldConfig(channel_count=1, **cfg), log=lambda _t: None))


def airborne(g: LoopbackGcs, sysid: int = 1, alt: float = 2.5) -> None:
    assert g.command(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.command(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == ACCEPTED
    g.run(alt / 1.5 + 3.0)
    assert g.autopilot(sysid).mode is PX4Mode.HOLD


# --- HEARTBEAT and SYS_STATUS ---------------------------------------------------------------
def test_heartbeat_is_a_px4_quadrotor_with_custom_modes() -> None:
    g = make()
    g.run(1.0)
    hb = g.latest[(1, "HEARTBEAT")]
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == (AUTO << 16) | (mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER << 24)


def test_sys_status_reports_sensors_and_prearm() -> None:
    g = make()
    g.run(1.0)
    st = g.latest[(1, "SYS_STATUS")]
    needed = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
              | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS)
    assert st.onboard_control_sensors_health & needed == needed
    assert st.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK


# --- arming ---------------------------------------------------------------------------------
def test_arming_without_rc_is_allowed_by_default_and_refused_when_rc_required() -> None:
    g = make(2)
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert g.autopilot(1).armed
    # COM_RC_IN_MODE = 0 (RC required): refused, with the reason, and no pre-arm bit.
    g.send(2, mavlink.MAVLink_param_set_message(
        2, 1, b"COM_RC_IN_MODE", struct.unpack("<f", struct.pack("<i", 0))[0],
        mavlink.MAV_PARAM_TYPE_INT32))
    assert g.command(2, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
    assert not g.autopilot(2).armed
    assert any("manual control" in t for t in g.statustexts(2))
    g.run(1.0)
    assert not g.latest[(2, "SYS_STATUS")].onboard_control_sensors_health & (
        mavlink.MAV_SYS_STATUS_PREARM_CHECK)


def test_disarm_in_air_is_denied_unless_forced() -> None:
    g = make()
    airborne(g)
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == DENIED
    assert g.autopilot(1).armed
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == ACCEPTED
    assert not g.autopilot(1).armed


def test_auto_disarm_when_armed_without_takeoff() -> None:
    g = make()
    g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    g.run(9.0)
    assert g.autopilot(1).armed
    g.run(2.0)  # COM_DISARM_PRFLT = 10 s
    assert not g.autopilot(1).armed


# --- takeoff and land -----------------------------------------------------------------------
def test_takeoff_climbs_to_mis_takeoff_alt_then_holds() -> None:
    g = make()
    airborne(g)
    g.run(2.0)
    z = g.latest[(1, "LOCAL_POSITION_NED")].z
    assert z == pytest.approx(-2.5, abs=0.1)
    assert g.latest[(1, "EXTENDED_SYS_STATE")].landed_state == mavlink.MAV_LANDED_STATE_IN_AIR


def test_takeoff_param7_is_amsl() -> None:
    g = make()
    g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    home_alt = g.autopilot(1).home_geodetic[2]
    g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan,
              home_alt + 6.0)
    g.run(9.0)
    rel = g.latest[(1, "GLOBAL_POSITION_INT")].relative_alt / 1000.0
    assert rel == pytest.approx(6.0, abs=0.15)


def test_land_disarms_after_touchdown() -> None:
    g = make()
    airborne(g)
    assert g.command(1, mavlink.MAV_CMD_NAV_LAND) == ACCEPTED
    g.run(2.5 / 0.7 + 4.0)
    assert not g.autopilot(1).armed
    assert any("Disarmed by landing" in t for t in g.statustexts(1))


def test_land_descends_at_the_descent_limit_above_mpc_land_alt1_then_slows() -> None:
    """As PX4: MPC_Z_VEL_MAX_DN (1.5 m/s) high up, MPC_LAND_SPEED (0.7 m/s) below
    MPC_LAND_ALT1 (10 m)."""
    g = make()
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 30.0,
                                                mavlink.MAV_PARAM_TYPE_REAL32))
    airborne(g, alt=30.0)
    assert g.command(1, mavlink.MAV_CMD_NAV_LAND) == ACCEPTED
    g.run(3.0)  # into the descent
    high = -g.world.fleet.vel_ned_m_s[0, 2]
    g.run((30.0 - 12.0) / 1.5)  # down to below 10 m
    assert -g.world.fleet.pos_ned_m[0, 2] < 10.0
    g.run(1.0)
    low = -g.world.fleet.vel_ned_m_s[0, 2]
    assert high == pytest.approx(-1.5, abs=0.15), high
    assert low == pytest.approx(-0.7, abs=0.1), low


def test_rtl_returns_home_and_lands() -> None:
    g = make()
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"RTL_RETURN_ALT", 5.0,
                                                mavlink.MAV_PARAM_TYPE_REAL32))
    airborne(g)
    g.autopilot(1).home_ned_m = (4.0, 3.0, 0.0)  # pretend home is elsewhere
    assert g.command(1, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED
    g.run(30.0)
    lp = g.latest[(1, "LOCAL_POSITION_NED")]
    assert (lp.x, lp.y) == (pytest.approx(4.0, abs=0.3), pytest.approx(3.0, abs=0.3))
    assert not g.autopilot(1).armed


# --- flight termination and motor cuts ---------------------------------------------------
def test_flight_termination_lasts_until_reboot() -> None:
    g = make()
    airborne(g)
    assert g.command(1, mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1) == ACCEPTED
    ap = g.autopilot(1)
    assert not ap.armed and ap.terminated
    g.run(3.0)  # it falls to the ground
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == DENIED  # forced too
    assert any("flight termination active" in t for t in g.statustexts(1))
    g.run(1.0)
    assert not ap.armed and ap.terminated
    assert g.latest[(1, "HEARTBEAT")].system_status == mavlink.MAV_STATE_FLIGHT_TERMINATION
    assert not g.latest[(1, "SYS_STATUS")].onboard_control_sensors_health & (
        mavlink.MAV_SYS_STATUS_PREARM_CHECK)


def test_disarm_on_offboard_loss_is_no_flight_termination() -> None:
    g = make()
    g.send(1, mavlink.MAVLink_param_set_message(
        1, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 7))[0],
        mavlink.MAV_PARAM_TYPE_INT32))
    airborne(g)
    g.setpoint(1, VEL_YAW)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(4.0)  # the setpoints stop: motors cut after COM_OF_LOSS_T, it falls
    ap = g.autopilot(1)
    assert not ap.armed and not ap.terminated
    assert any("offboard signal lost, disarming" in t for t in g.statustexts(1))
    assert all(hb.system_status != mavlink.MAV_STATE_FLIGHT_TERMINATION
               for hb in g.of_type("HEARTBEAT", 1))
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED


# --- offboard -------------------------------------------------------------------------------
def test_offboard_refused_without_a_setpoint_stream() -> None:
    g = make()
    airborne(g)
    assert g.set_mode_px4(1, OFFBOARD) == DENIED
    assert g.autopilot(1).mode is PX4Mode.HOLD
    assert any("Offboard" in t for t in g.statustexts(1))


def test_offboard_velocity_is_followed_and_loss_falls_back_to_hold() -> None:
    g = make()
    airborne(g)
    g.setpoint(1, VEL_YAW, vel=(2.0, 0.0, 0.0))
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(6.0, each_tick=lambda: g.setpoint(1, VEL_YAW, vel=(2.0, 0.0, 0.0)))
    lp = g.latest[(1, "LOCAL_POSITION_NED")]
    assert lp.vx == pytest.approx(2.0, abs=0.05)
    assert g.autopilot(1).mode is PX4Mode.OFFBOARD
    g.run(0.9)  # COM_OF_LOSS_T = 1 s
    assert g.autopilot(1).mode is PX4Mode.OFFBOARD
    g.run(0.3)
    assert g.autopilot(1).mode is PX4Mode.HOLD
    assert any("offboard signal lost" in t for t in g.statustexts(1))


def test_offboard_loss_action_is_a_parameter() -> None:
    g = make()
    g.send(1, mavlink.MAVLink_param_set_message(
        1, 1, b"COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 4))[0],
        mavlink.MAV_PARAM_TYPE_INT32))
    airborne(g)
    g.setpoint(1, VEL_YAW)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(1.5)
    assert g.autopilot(1).mode is PX4Mode.LAND


def test_velocity_xy_with_position_z_holds_altitude() -> None:
    g = make()
    airborne(g)
    pos = (0.0, 0.0, -5.0)
    g.setpoint(1, VEL_XY_POS_Z, pos=pos, vel=(0.0, 1.0, 0.0))
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(8.0, each_tick=lambda: g.setpoint(1, VEL_XY_POS_Z, pos=pos, vel=(0.0, 1.0, 0.0)))
    lp = g.latest[(1, "LOCAL_POSITION_NED")]
    assert lp.z == pytest.approx(-5.0, abs=0.1)
    assert lp.vy == pytest.approx(1.0, abs=0.05)


def test_position_setpoint_is_reached() -> None:
    g = make()
    airborne(g)
    target = (6.0, -4.0, -3.0)
    mask = 0b110111111000  # position only (yaw and yaw rate ignored)
    g.setpoint(1, mask, pos=target)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(15.0, each_tick=lambda: g.setpoint(1, mask, pos=target))
    lp = g.latest[(1, "LOCAL_POSITION_NED")]
    assert (lp.x, lp.y, lp.z) == (pytest.approx(6.0, abs=0.1), pytest.approx(-4.0, abs=0.1),
                                  pytest.approx(-3.0, abs=0.1))


def test_body_ned_velocity_is_rotated_by_heading() -> None:
    g = make()
    airborne(g)
    ap = g.autopilot(1)
    ap.state.att_rad[2] = math.pi / 2  # heading east for the rotation
    g.setpoint(1, VEL_YAW | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE, vel=(1.0, 0.0, 0.0),
               frame=mavlink.MAV_FRAME_BODY_NED)
    assert ap.setpoint is not None and ap.setpoint.vel_ne_m_s is not None
    assert ap.setpoint.vel_ne_m_s[0] == pytest.approx(0.0, abs=1e-9)
    assert ap.setpoint.vel_ne_m_s[1] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("mask", "target"),
    [
        (VEL_YAW | mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET, 1),  # FORCE rejected
        (VEL_YAW, 7),  # not for this vehicle
        (0b110111111111, 1),  # nothing controlled
    ],
)
def test_unusable_setpoints_do_not_feed_the_stream(mask: int, target: int) -> None:
    g = make()
    airborne(g)
    g.send(1, mavlink.MAVLink_set_position_target_local_ned_message(
        0, target, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0))
    assert g.autopilot(1).setpoint is None
    assert g.set_mode_px4(1, OFFBOARD) == DENIED


def test_absurd_setpoint_values_are_clamped_or_refused() -> None:
    g = make()
    airborne(g)
    ap = g.autopilot(1)
    g.setpoint(1, VEL_YAW, vel=(1e30, math.nan, 0.0))  # x set, y NaN: refused
    assert ap.setpoint is None and ap.setpoint_rejects == 1
    g.setpoint(1, VEL_YAW, vel=(math.nan, math.nan, -math.inf))  # NaN = unset
    assert ap.setpoint is not None and ap.setpoint.vel_ne_m_s is None
    assert ap.setpoint.vel_d_m_s == -50.0 and ap.setpoint.clamped
    g.setpoint(1, 0b110111111000, pos=(1e30, 0.0, -3.0))
    assert ap.setpoint_rejects == 2
    g.setpoint(1, VEL_YAW, vel=(1e30, 0.0, 0.0))
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(3.0, each_tick=lambda: g.setpoint(1, VEL_YAW, vel=(1e30, 0.0, 0.0)))
    speed = g.latest[(1, "LOCAL_POSITION_NED")].vx
    assert 0.0 < speed <= 12.0 + 1e-6  # MPC_XY_VEL_MAX


# --- modes ----------------------------------------------------------------------------------
def test_manual_modes_are_refused_without_rc_and_unknown_modes_denied() -> None:
    g = make()
    assert g.set_mode_px4(1, mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL) == DENIED
    assert g.set_mode_px4(1, 42) == DENIED
    assert g.set_mode_px4(1, AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND) == ACCEPTED
    assert g.autopilot(1).mode is PX4Mode.LAND


# --- commands -------------------------------------------------------------------------------
def test_every_command_is_acked_and_unknown_ones_are_unsupported() -> None:
    g = make()
    assert g.command(1, 12345) == mavlink.MAV_RESULT_UNSUPPORTED
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, math.nan) == DENIED


def test_request_message_sends_autopilot_version_and_home() -> None:
    g = make()
    assert g.command(1, mavlink.MAV_CMD_REQUEST_MESSAGE,
                     mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    av = g.latest[(1, "AUTOPILOT_VERSION")]
    assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert g.command(1, mavlink.MAV_CMD_GET_HOME_POSITION) == ACCEPTED
    home = g.latest[(1, "HOME_POSITION")]
    assert home.latitude == round(g.autopilot(1).home_geodetic[0] * 1e7)


def test_set_message_interval_changes_the_rate_in_simulated_time() -> None:
    g = make()
    g.run(2.0)
    before = len(g.of_type("ATTITUDE"))
    assert g.command(1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                     50_000) == ACCEPTED
    g.run(2.0)
    after = len(g.of_type("ATTITUDE")) - before
    assert before == pytest.approx(20, abs=1)
    assert after == pytest.approx(40, abs=1)
    g.command(1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
    n = len(g.of_type("ATTITUDE"))
    g.run(1.0)
    assert len(g.of_type("ATTITUDE")) == n


def test_timesync_and_ping_are_answered() -> None:
    g = make()
    g.run(1.0)
    g.send(1, mavlink.MAVLink_timesync_message(0, 123456))
    ts = g.latest[(1, "TIMESYNC")]
    assert ts.ts1 == 123456 and ts.tc1 == pytest.approx(1.0e9, rel=0.05)
    g.send(1, mavlink.MAVLink_ping_message(777, 5, 0, 0))
    assert g.latest[(1, "PING")].time_usec == 777


# --- parameters -----------------------------------------------------------------------------
def test_param_list_read_and_set_change_behaviour() -> None:
    g = make()
    g.send(1, mavlink.MAVLink_param_request_list_message(1, 1))
    values = g.of_type("PARAM_VALUE")
    names = {v.param_id for v in values}
    assert {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "MAV_SYS_ID", "LNK_KV"} <= names
    assert len(values) == values[0].param_count
    sysid = next(v for v in values if v.param_id == "MAV_SYS_ID")
    assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 1  # bytewise
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 4.0,
                                                mavlink.MAV_PARAM_TYPE_REAL32))
    g.send(1, mavlink.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1))
    assert g.latest[(1, "PARAM_VALUE")].param_value == pytest.approx(4.0)
    airborne(g, alt=4.0)
    g.run(1.0)
    assert g.latest[(1, "LOCAL_POSITION_NED")].z == pytest.approx(-4.0, abs=0.1)


def test_param_set_refuses_nan_out_of_range_and_read_only() -> None:
    g = make()
    for name, value in [(b"MIS_TAKEOFF_ALT", math.nan), (b"MIS_TAKEOFF_ALT", 1e30),
                        (b"LNK_IXX", 0.5)]:
        g.send(1, mavlink.MAVLink_param_set_message(1, 1, name, value,
                                                    mavlink.MAV_PARAM_TYPE_REAL32))
    assert g.autopilot(1).params.get("MIS_TAKEOFF_ALT") == 2.5
    assert g.autopilot(1).params.rejected_sets == 3
    assert g.latest[(1, "PARAM_VALUE")].param_id == "LNK_IXX"


def test_model_parameters_are_shared_by_the_world() -> None:
    g = make(2)
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"LNK_U_MAX", 3.0,
                                                mavlink.MAV_PARAM_TYPE_REAL32))
    assert g.world.fleet.params.u_max_m_s2 == 3.0
    assert g.autopilot(2).params.get("LNK_U_MAX") == 3.0


# --- what PX4 says (v1.15's texts) ------------------------------------------------------------
def test_takeoff_without_altitude_says_it_uses_the_default() -> None:
    g = make()
    airborne(g)
    assert "Using default takeoff altitude: 2.5 m" in g.statustexts(1)


def test_takeoff_altitude_is_a_default_not_a_minimum() -> None:
    """PX4 >= 1.14: a param7 above the vehicle but below MIS_TAKEOFF_ALT is flown to."""
    g = make()
    g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    home_alt = g.autopilot(1).home_geodetic[2]
    g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan,
              home_alt + 1.5)
    g.run(6.0)
    assert g.latest[(1, "LOCAL_POSITION_NED")].z == pytest.approx(-1.5, abs=0.1)
    assert not any("takeoff altitude" in t for t in g.statustexts(1))


def test_takeoff_below_the_vehicle_is_already_higher_and_does_not_climb() -> None:
    g = make()
    g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    home_alt = g.autopilot(1).home_geodetic[2]
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan,
                     math.nan, home_alt - 5.0) == ACCEPTED
    g.run(3.0)
    assert "Already higher than takeoff altitude" in g.statustexts(1)
    assert g.autopilot(1).landed


def test_refused_arming_says_the_check_then_the_summary() -> None:
    g = make()
    assert g.set_mode_px4(1, AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
    texts = g.statustexts(1)  # (the summary's 51 characters come in two chunks)
    assert texts[-3:] == ["Mode not suitable for arming",
                          "Arming denied: Resolve system health failures firs", "t"]
    g.setpoint(1, VEL_YAW)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(0.6)  # the stream stopped: too old for arming, not yet lost (COM_OF_LOSS_T)
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
    assert "No offboard signal" in g.statustexts(1)
