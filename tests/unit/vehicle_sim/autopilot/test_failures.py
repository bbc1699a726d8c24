"""MAV_CMD_INJECT_FAILURE and PX4's failsafes it exercises, sans I/O (vehicle_sim/autopilot/
failures.py, px4_failsafe.py): SYS_FAILURE_EN, GPS off, motor off, battery empty, the MAVLink
signal cut, the GCS-link-loss failsafe; on simulated time only."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, PX4Mode
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
INJECT = mavlink.MAV_CMD_INJECT_FAILURE
GPS = mavlink.FAILURE_UNIT_SENSOR_GPS
BATTERY = mavlink.FAILURE_UNIT_SYSTEM_BATTERY
MOTOR = mavlink.FAILURE_UNIT_SYSTEM_MOTOR
LINK = mavlink.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL
OK, OFF = mavlink.FAILURE_TYPE_OK, mavlink.FAILURE_TYPE_OFF
GPS_HEALTH = mavlink.MAV_SYS_STATUS_SENSOR_GPS
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


def make(kind: AutopilotKind = AutopilotKind.PX4, enabled: bool = True) -> LoopbackGcs:
    cfg = WorldConfig(personality=kind, channel_count=1)
    g = LoopbackGcs(World(np.array([[0.0, 0.0]]), cfg, log=lambda _t: None))
    if enabled:
        set_int(g, "SYS_FAILURE_EN", 1)
    return g


def set_int(g: LoopbackGcs, name: str, value: int) -> None:
    """PARAM_SET of a PX4 integer (bytewise in the float, as MAVSDK's set_param_int)."""
    g.send(1, mavlink.MAVLink_param_set_message(
        1, 1, name.encode(), struct.unpack("<f", struct.pack("<i", value))[0],
        mavlink.MAV_PARAM_TYPE_INT32))
    assert g.autopilot(1).params.get(name) == value


def set_real(g: LoopbackGcs, name: str, value: float) -> None:
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, name.encode(), value,
                                                mavlink.MAV_PARAM_TYPE_REAL32))


def airborne(g: LoopbackGcs, alt_m: float = 10.0) -> None:
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    home = g.autopilot(1).home_geodetic[2]
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan,
                     math.nan, home + alt_m) == ACCEPTED
    g.run(alt_m / 1.5 + 3.0)
    assert g.autopilot(1).mode is PX4Mode.HOLD


def up_m(g: LoopbackGcs) -> float:
    return float(-g.latest[(1, "LOCAL_POSITION_NED")].z)


def texts(g: LoopbackGcs) -> list[str]:
    """The vehicle's STATUSTEXTs, the chunks of a long one (same id) joined."""
    out: list[str] = []
    open_ids: dict[int, int] = {}
    for m in g.of_type("STATUSTEXT", 1):
        text = m.text if isinstance(m.text, str) else m.text.decode("ascii", "replace")
        text = text.rstrip("\x00")
        if m.id and m.id in open_ids:
            out[open_ids[m.id]] += text
        else:
            out.append(text)
            if m.id:
                open_ids[m.id] = len(out) - 1
    return out


# --- the command ----------------------------------------------------------------------------
def test_sys_failure_en_is_a_px4_int_parameter_off_by_default_and_denies() -> None:
    g = make(enabled=False)
    g.send(1, mavlink.MAVLink_param_request_read_message(1, 1, b"SYS_FAILURE_EN", -1))
    pv = g.latest[(1, "PARAM_VALUE")]
    assert pv.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0
    assert g.command(1, INJECT, GPS, OFF, 0) == DENIED
    set_int(g, "SYS_FAILURE_EN", 1)
    assert g.command(1, INJECT, GPS, OFF, 0) == ACCEPTED


@pytest.mark.parametrize(("unit", "kind", "instance"), [
    (mavlink.FAILURE_UNIT_SENSOR_GYRO, OFF, 0),  # not simulated
    (GPS, mavlink.FAILURE_TYPE_STUCK, 0),  # a type link-sim does not simulate
    (BATTERY, OFF, 1),  # PX4's battery simulator: instance 0 only
    (MOTOR, OFF, 9),  # beyond PX4's 8 ESC slots
    (GPS, math.nan, 0),
])
def test_units_and_types_not_simulated_are_unsupported(unit: float, kind: float,
                                                       instance: int) -> None:
    assert make().command(1, INJECT, unit, kind, instance) == UNSUPPORTED


def test_arducopter_has_no_inject_failure() -> None:
    assert make(AutopilotKind.ARDUPILOT, enabled=False).command(1, INJECT, GPS, OFF, 0) == (
        UNSUPPORTED)


# --- GPS ------------------------------------------------------------------------------------
def test_gps_off_on_the_ground_no_fix_no_health_no_arming_and_ok_restores() -> None:
    g = make()
    assert g.command(1, INJECT, GPS, OFF, 0) == ACCEPTED
    g.run(1.1)
    gps = g.latest[(1, "GPS_RAW_INT")]
    assert gps.fix_type == mavlink.GPS_FIX_TYPE_NO_GPS and gps.satellites_visible == 0
    health = g.latest[(1, "SYS_STATUS")].onboard_control_sensors_health
    assert not health & GPS_HEALTH and not health & PREARM
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
    assert "Arming denied: Resolve system health failures first" in texts(g)
    assert g.command(1, INJECT, GPS, OK, 0) == ACCEPTED
    g.run(1.1)
    assert g.latest[(1, "GPS_RAW_INT")].fix_type == mavlink.GPS_FIX_TYPE_3D_FIX
    assert g.latest[(1, "SYS_STATUS")].onboard_control_sensors_health & GPS_HEALTH
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED


def test_gps_off_in_flight_descends_after_the_dead_reckoning_time() -> None:
    g = make()
    airborne(g)
    assert g.command(1, INJECT, GPS, OFF, 0) == ACCEPTED
    g.run(4.8)  # EKF2_NOAID_TOUT = 5 s: still dead reckoning in Hold
    assert g.autopilot(1).mode is PX4Mode.HOLD
    g.run(0.4)
    assert g.autopilot(1).mode is PX4Mode.LAND  # Descend, which PX4 reports as Land
    assert "Failsafe activated: Autopilot disengaged, switching to Descend" in texts(g)
    assert g.set_mode_px4(1, 4, 3) == DENIED  # Hold needs a position
    assert "Switching to Hold is currently not possible" in texts(g)
    g.run(20.0)
    assert not g.autopilot(1).armed  # landed and disarmed


def test_gps_off_does_not_stop_offboard_attitude_control() -> None:
    g = make()
    airborne(g)
    att = mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0,
                                                      0, 0.5)
    g.send(1, att)
    assert g.set_mode_px4(1, 6) == ACCEPTED
    assert g.command(1, INJECT, GPS, OFF, 0) == ACCEPTED
    g.run(8.0, each_tick=lambda: g.send(1, att))
    assert g.autopilot(1).mode is PX4Mode.OFFBOARD


# --- motors ---------------------------------------------------------------------------------
def test_motor_off_needs_ca_failure_mode_then_the_vehicle_falls() -> None:
    g = make()
    airborne(g)
    assert g.command(1, INJECT, MOTOR, OFF, 1) == ACCEPTED
    g.run(1.0)  # CA_FAILURE_MODE = 0: PX4's allocator ignores the stop
    assert up_m(g) == pytest.approx(10.0, abs=0.2)
    set_int(g, "CA_FAILURE_MODE", 1)
    g.run(0.8)
    assert g.latest[(1, "LOCAL_POSITION_NED")].vz > 5.0  # no thrust: falling
    assert g.command(1, INJECT, MOTOR, OK, 1) == ACCEPTED  # restored in time: it recovers
    g.run(6.0)
    assert up_m(g) > 3.0 and g.latest[(1, "LOCAL_POSITION_NED")].vz < 0.5
    assert g.command(1, INJECT, MOTOR, OFF, 0) == ACCEPTED  # all of them
    g.run(8.0)
    assert up_m(g) < 0.05
    assert not g.autopilot(1).armed  # crashed: the land detector disarms


# --- battery --------------------------------------------------------------------------------
def test_battery_off_is_empty_warns_and_refuses_arming() -> None:
    g = make()
    airborne(g)
    assert g.command(1, INJECT, BATTERY, OFF, 0) == ACCEPTED
    g.run(2.1)
    assert g.latest[(1, "SYS_STATUS")].battery_remaining == 0
    bat = g.latest[(1, "BATTERY_STATUS")]
    assert bat.battery_remaining == 0
    assert bat.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    assert "Emergency battery level, land immediately" in texts(g)
    assert g.autopilot(1).mode is PX4Mode.HOLD  # COM_LOW_BAT_ACT = 0: a warning only
    assert g.command(1, mavlink.MAV_CMD_NAV_LAND) == ACCEPTED
    g.run(20.0)
    assert not g.autopilot(1).armed
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
    assert "Emergency battery level" in texts(g)
    assert g.command(1, INJECT, BATTERY, OK, 0) == ACCEPTED
    g.run(2.1)
    assert g.latest[(1, "BATTERY_STATUS")].battery_remaining > 90
    assert g.set_mode_px4(1, 4, 3) == ACCEPTED  # Hold (Land is not armable)
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED


def test_com_low_bat_act_returns_at_critical_and_lands_at_emergency() -> None:
    g = make()
    set_int(g, "COM_LOW_BAT_ACT", 3)
    airborne(g)
    ap = g.autopilot(1)
    ap.battery_pct = 14.0  # below BAT_LOW_THR (15 %)
    g.run(0.1)
    assert "Low battery level, return advised" in texts(g)
    assert ap.mode is PX4Mode.HOLD
    ap.battery_pct = 6.0  # below BAT_CRIT_THR (7 %)
    g.run(0.1)
    assert "Critical battery level: switching to RTL" in texts(g)
    assert ap.mode is PX4Mode.RTL
    ap.battery_pct = 4.0  # below BAT_EMERGEN_THR (5 %)
    g.run(0.1)
    assert "Emergency battery level: switching to Land" in texts(g)
    assert ap.mode is PX4Mode.LAND


def test_battery_off_with_com_low_bat_act_land_lands() -> None:
    g = make()
    set_int(g, "COM_LOW_BAT_ACT", 2)
    airborne(g)
    assert g.command(1, INJECT, BATTERY, OFF, 0) == ACCEPTED
    g.run(0.1)
    assert g.autopilot(1).mode is PX4Mode.LAND
    assert "Emergency battery level: switching to Land" in texts(g)


# --- the MAVLink signal and PX4's GCS-link-loss failsafe ------------------------------------
def gcs_heartbeat(g: LoopbackGcs) -> None:
    g.send(1, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS,
                                                mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))


def test_mavlink_signal_off_silences_the_vehicle_until_ok() -> None:
    g = make()
    assert g.command(1, INJECT, LINK, OFF, 0) == ACCEPTED  # the ACK still goes out
    g.run(0.1)
    before = len(g.received)
    g.send(1, mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                                   0, 1, 0, 0, 0, 0, 0, 0))
    g.run(3.0)
    assert len(g.received) == before  # no telemetry, no COMMAND_ACK
    assert not g.autopilot(1).armed  # and the command was not read
    assert g.command(1, INJECT, LINK, OK, 0) == ACCEPTED
    g.run(1.1)
    assert g.of_type("HEARTBEAT", 1)[-1] is g.latest[(1, "HEARTBEAT")]
    assert len(g.received) > before + 3


def test_gcs_link_loss_triggers_nav_dll_act_and_is_regained() -> None:
    g = make()
    set_int(g, "NAV_DLL_ACT", 2)  # Return
    airborne(g)
    gcs_heartbeat(g)
    g.run(9.5, each_tick=None)
    assert g.autopilot(1).mode is PX4Mode.HOLD
    g.run(0.7)  # COM_DL_LOSS_T = 10 s after the last GCS HEARTBEAT
    assert "Connection to ground station lost" in texts(g)
    assert "GCS connection loss: switching to RTL" in texts(g)
    assert g.autopilot(1).mode is PX4Mode.RTL
    gcs_heartbeat(g)
    g.run(0.1)
    assert "GCS connection regained" in texts(g)


def test_cut_link_with_nav_dll_act_hold_holds_after_com_dl_loss_t() -> None:
    g = make()
    set_int(g, "NAV_DLL_ACT", 1)  # Hold
    airborne(g)
    att = mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 2503, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)
    g.send(1, att)
    assert g.set_mode_px4(1, 6) == ACCEPTED

    def stream() -> None:
        gcs_heartbeat(g)
        g.send(1, att)

    g.run(1.0, each_tick=stream)
    assert g.command(1, INJECT, LINK, OFF, 0) == ACCEPTED
    g.run(0.8, each_tick=stream)  # setpoints no longer arrive: offboard loss first (1 s)
    g.run(0.5, each_tick=stream)
    assert g.autopilot(1).mode is PX4Mode.HOLD
    g.run(10.0, each_tick=stream)
    assert g.autopilot(1).failures.gcs_lost
    assert g.autopilot(1).failures.link_dropped > 100


def test_a_long_statustext_goes_in_chunks_of_one_id() -> None:
    g = make()
    g.command(1, INJECT, GPS, OFF, 0)
    assert g.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == DENIED
    chunks = [m for m in g.of_type("STATUSTEXT", 1) if m.id]
    ids = sorted({m.id for m in chunks})
    assert len(ids) == 2  # two long texts, an id each, two chunks each
    for i in ids:
        assert [m.chunk_seq for m in chunks if m.id == i] == [0, 1]
    assert texts(g)[-2:] == ["Navigation error: No valid global position estimate",
                             "Arming denied: Resolve system health failures first"]
