"""The telemetry an autopilot sends, built from its state: HEARTBEAT, SYS_STATUS, positions,
attitude, battery, home, the LATCH report, AUTOPILOT_VERSION.

`stream(ap, t_s)` queues what each channel's stream schedule (streams.py) has due; a message
due on two channels is built once. What differs per personality (HEARTBEAT's autopilot and
mode flags, the firmware version, the parameter encoding capability) is read from it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.latch import LATCH_REPORT_NAME
from vehicle_sim.autopilot import readiness
from vehicle_sim.autopilot.navigation import (
    GUIDED_NAVS,
    LANDING_STATES,
    MANUAL_GUIDED_NAVS,
    TAKEOFF_STATES,
)
from vehicle_sim.codec import OutMsg

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

M = mavlink
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
BATTERY_CELLS = 4
BATTERY_FULL_CELL_V = 4.15
UINT16_MAX = 0xFFFF
#: AUTOPILOT_VERSION capabilities of every personality (plus its parameter encoding).
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)


def stream(ap: Vehicle, t_s: float) -> None:
    """Queue every message due at t_s on each channel."""
    cache: dict[int, OutMsg] = {}
    for channel, streams in enumerate(ap.streams):
        if t_s + 1e-9 < streams.earliest_s:
            continue
        for mid in streams.due(t_s):
            m = cache.get(mid)
            if m is None:
                m = cache[mid] = build(ap, mid)
            ap.send(channel, m)


def build(ap: Vehicle, mid: int) -> OutMsg:
    """One telemetry message (a STREAMABLE id) from the current state."""
    return BUILDERS[mid](ap)


# --- status -------------------------------------------------------------------------------
def base_mode(ap: Vehicle) -> int:
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if ap.nav in MANUAL_GUIDED_NAVS:
        flags |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    elif ap.nav in GUIDED_NAVS:
        flags |= ap.personality.guided_mode_flags
    else:
        flags |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if ap.armed:
        flags |= M.MAV_MODE_FLAG_SAFETY_ARMED
    return int(flags)


def landed_state(ap: Vehicle) -> int:
    state = ap.nav_state
    if ap.landed:
        if ap.armed and state in TAKEOFF_STATES:
            return int(M.MAV_LANDED_STATE_TAKEOFF)
        return int(M.MAV_LANDED_STATE_ON_GROUND)
    if state in TAKEOFF_STATES:
        return int(M.MAV_LANDED_STATE_TAKEOFF)
    if state in LANDING_STATES:
        return int(M.MAV_LANDED_STATE_LANDING)
    return int(M.MAV_LANDED_STATE_IN_AIR)


def _heartbeat(ap: Vehicle) -> OutMsg:
    if ap.terminated:
        status = M.MAV_STATE_FLIGHT_TERMINATION
    else:
        status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
    return OutMsg(M.MAVLink_heartbeat_message, M.MAV_TYPE_QUADROTOR,
                  ap.personality.kind.mav_autopilot, base_mode(ap),
                  ap.personality.custom_mode(ap.mode), status, 3)


def _sys_status(ap: Vehicle) -> OutMsg:
    health = SENSORS | (PREARM if ap.prearm_failure() is None else 0)
    if not readiness.gps_fixed(ap):
        health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
    volts = _battery_voltage_v(ap)
    return OutMsg(M.MAVLink_sys_status_message, SENSORS | PREARM, SENSORS | PREARM,
                  health, 200, round(volts * 1000), -1, round(_battery_pct(ap)), 0,
                  min(ap.comm_errors, UINT16_MAX), 0, 0, 0, 0, 0, 0, 0)


def _extended_sys_state(ap: Vehicle) -> OutMsg:
    return OutMsg(M.MAVLink_extended_sys_state_message, M.MAV_VTOL_STATE_UNDEFINED,
                  landed_state(ap))


def _system_time(ap: Vehicle) -> OutMsg:
    unix_us = int((ap.cfg.unix_epoch_at_start_s + ap.cfg.boot_at_s + ap.t_s) * 1e6)
    return OutMsg(M.MAVLink_system_time_message, unix_us, _time_boot_ms(ap))


def _latch_report(ap: Vehicle) -> OutMsg:
    return OutMsg(M.MAVLink_named_value_int_message, _time_boot_ms(ap),
                  LATCH_REPORT_NAME.encode("ascii"), ap.latch_leader)


def _battery_pct(ap: Vehicle) -> float:
    return ap.failures.reported_pct(ap.battery_pct)


def _battery_voltage_v(ap: Vehicle) -> float:
    return BATTERY_CELLS * (3.5 + (BATTERY_FULL_CELL_V - 3.5) * _battery_pct(ap) / 100.0)


def _battery_status(ap: Vehicle) -> OutMsg:
    cell_mv = round(_battery_voltage_v(ap) / BATTERY_CELLS * 1000)
    cells = [cell_mv] * BATTERY_CELLS + [UINT16_MAX] * (10 - BATTERY_CELLS)
    # PX4's battery warning (none, low, critical, emergency) is MAV_BATTERY_CHARGE_STATE - 1
    charge_state = M.MAV_BATTERY_CHARGE_STATE_OK + min(ap.failures.battery_warning, 3)
    return OutMsg(M.MAVLink_battery_status_message, 0, M.MAV_BATTERY_FUNCTION_ALL,
                  M.MAV_BATTERY_TYPE_LIPO, 2500, cells, -1, -1, -1,
                  round(_battery_pct(ap)), 0, charge_state, [0, 0, 0, 0], 0, 0)


def autopilot_version(ap: Vehicle) -> OutMsg:
    p = ap.personality
    uid = 0x4C494E4B00000000 | ap.sysid  # "LINK" + sysid
    return OutMsg(M.MAVLink_autopilot_version_message, CAPABILITIES | p.param_capability,
                  p.firmware_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)


# --- position and attitude ----------------------------------------------------------------
def _global_position_int(ap: Vehicle) -> OutMsg:
    lat, lon, alt = ap.world.geodetic(ap.row)
    s = ap.state
    v = s.vel_ned_m_s
    return OutMsg(M.MAVLink_global_position_int_message, _time_boot_ms(ap),
                  _deg_e7(lat), _deg_e7(lon), _mm(alt), _mm(alt - ap.home_geodetic[2]),
                  _cm(v[0]), _cm(v[1]), _cm(v[2]), _cdeg_heading(s.att_rad[2]))


def _local_position_ned(ap: Vehicle) -> OutMsg:
    s = ap.state
    p, v, b = s.pos_ned_m, s.vel_ned_m_s, ap.boot
    return OutMsg(M.MAVLink_local_position_ned_message, _time_boot_ms(ap),
                  p[0] - b[0], p[1] - b[1], p[2] - b[2], v[0], v[1], v[2])


def _gps_raw_int(ap: Vehicle) -> OutMsg:
    if not readiness.gps_fixed(ap):  # failed (no receiver data) or no fix yet after boot
        fix = M.GPS_FIX_TYPE_NO_GPS if ap.failures.gps_off else M.GPS_FIX_TYPE_NO_FIX
        return OutMsg(M.MAVLink_gps_raw_int_message, int(ap.t_s * 1e6), fix, 0, 0, 0,
                      UINT16_MAX, UINT16_MAX, UINT16_MAX, UINT16_MAX, 0, 0, 0, 0, 0, 0, 0)
    lat, lon, alt = ap.world.gnss_fix(ap.row)  # the receiver's fix, not the EKF's estimate
    v = ap.state.vel_ned_m_s
    ground_speed = math.hypot(v[0], v[1])
    cog = _cdeg_heading(math.atan2(v[1], v[0])) if ground_speed > 0.1 else UINT16_MAX
    # eph, epv: HDOP 0.7 and VDOP 1.0 x 100 (as PX4 SIH); h_acc (mm): the estimator noise
    # model's error per axis, 0 without noise (the estimate is the truth).
    fix_type, h_acc_mm = ap.world.gnss_accuracy()
    if fix_type is None:
        fix_type = ap.personality.gps_fix_type
    return OutMsg(M.MAVLink_gps_raw_int_message, int(ap.t_s * 1e6),
                  fix_type, _deg_e7(lat), _deg_e7(lon), _mm(alt), 70, 100,
                  _cm(ground_speed), cog, ap.personality.gps_satellites, _mm(alt), h_acc_mm,
                  500, 50, 0, 0)


def _home_position(ap: Vehicle) -> OutMsg:
    lat, lon, alt = ap.home_geodetic
    h, b = ap.home_ned_m, ap.boot
    return OutMsg(M.MAVLink_home_position_message, _deg_e7(lat), _deg_e7(lon),
                  _mm(alt), h[0] - b[0], h[1] - b[1], h[2] - b[2], [1.0, 0.0, 0.0, 0.0],
                  0.0, 0.0, 0.0, int(ap.t_s * 1e6))


def _attitude(ap: Vehicle) -> OutMsg:
    a, r = ap.state.att_rad, ap.state.rates_body_rad_s
    return OutMsg(M.MAVLink_attitude_message, _time_boot_ms(ap), a[0], a[1],
                  math.remainder(a[2], 2.0 * math.pi), r[0], r[1], r[2])


def _attitude_quaternion(ap: Vehicle) -> OutMsg:
    q = _quaternion(ap.state.att_rad)
    r = ap.state.rates_body_rad_s
    return OutMsg(M.MAVLink_attitude_quaternion_message, _time_boot_ms(ap), *q,
                  r[0], r[1], r[2], [0.0, 0.0, 0.0, 0.0])


def _vfr_hud(ap: Vehicle) -> OutMsg:
    v = ap.state.vel_ned_m_s
    speed = math.hypot(v[0], v[1])
    heading = round(math.degrees(ap.state.att_rad[2])) % 360
    throttle = 50 if ap.armed else 0
    return OutMsg(M.MAVLink_vfr_hud_message, speed, speed, heading, throttle,
                  ap.world.geodetic(ap.row)[2], -v[2])


def _mission_current(ap: Vehicle) -> OutMsg:
    return ap.mission.current_message()


#: The builder of each STREAMABLE message id.
BUILDERS: Mapping[int, Callable[[Vehicle], OutMsg]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_NAMED_VALUE_INT: _latch_report,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
    M.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: _mission_current,
}


# --- units --------------------------------------------------------------------------------
def _time_boot_ms(ap: Vehicle) -> int:
    return int(ap.t_s * 1000.0) & 0xFFFFFFFF


def _deg_e7(deg: float) -> int:
    return max(min(round(deg * 1e7), 2**31 - 1), -(2**31))


def _mm(m: float) -> int:
    return max(min(round(m * 1000.0), 2**31 - 1), -(2**31))


def _cm(m_s: float) -> int:
    return max(min(round(m_s * 100.0), 32767), -32768)


def _cdeg_heading(yaw_rad: float) -> int:
    return round(math.degrees(yaw_rad) * 100.0) % 36000


def _quaternion(att: list[float]) -> tuple[float, float, float, float]:
    cr, sr = math.cos(att[0] / 2), math.sin(att[0] / 2)
    cp, sp = math.cos(att[1] / 2), math.sin(att[1] / 2)
    cy, sy = math.cos(att[2] / 2), math.sin(att[2] / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
