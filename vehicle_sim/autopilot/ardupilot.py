"""The ArduCopter personality (4.5 rules), as ArduCopter SITL boots and streams.

It streams nothing but HEARTBEAT on a channel until a ground station asks (SRn_* rates,
REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL: ardupilot_streams.py), and its EKF and GPS take
USING_GPS_S simulated seconds after boot to be ready (its AP_NavEKF3 STATUSTEXTs on the way;
"PreArm: ..." refusals until then; GPS_RAW_INT fix 6, 10 satellites, as SITL's GPS).
`ArduCopterPreset` is the same firmware with PX4-like streams preset and ready at boot: the
in-process default of AutopilotKind.ARDUPILOT (registry.py), for runs that neither ask for
streams nor wait for an EKF.

Modes are ArduCopter's mode numbers; it boots in STABILIZE and arms in the modes of
`ARMABLE` (AUTO, RTL and LAND refuse: "Mode not armable"); every mode it knows is accepted.
NAV_TAKEOFF works in GUIDED only, armed and landed (param7 is the altitude above the vehicle);
the takeoff ends in GUIDED, stopped.

Setpoints are read in GUIDED only, all-or-nothing per group: any ignored position axis drops
the whole position, likewise velocity and acceleration, so a "velocity xy + position z" mask
leaves nothing and the vehicle stops where it is (as does any refused setpoint). It accepts
the offset frames too (LOCAL_OFFSET_NED, BODY_OFFSET_NED; BODY_NED positions are offsets as
well). A velocity or acceleration target lapses after GUID_TIMEOUT: the vehicle stops, still
GUIDED. SET_ATTITUDE_TARGET is GUIDED's angle control (attitude.py): thrust as a climb rate
unless GUID_OPTIONS says thrust; after GUID_TIMEOUT it levels. It disarms at touchdown in
LAND and RTL, and DISARM_DELAY after landing otherwise.

AUTO flies the mission (mission_flight.py) from item 1 (item 0 is home), waypoints within
WPNAV_RADIUS (or the item's param2); armed on the ground it refuses AUTO unless the first item
is a takeoff ("Auto: Missing Takeoff Cmd"); a NAV_RETURN_TO_LAUNCH item returns in AUTO; each
item reached says "Reached command #N". MAV_CMD_MISSION_START needs armed motors. Fences are
stored and returned, not enforced (FENCE_ENABLE is not simulated). DO_REPOSITION and a
MISSION_ITEM_INT with current = 2 fly to a place in GUIDED (reposition.py).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode
from vehicle_sim.autopilot import ardupilot_streams, readiness
from vehicle_sim.autopilot.attitude import copter_attitude, level
from vehicle_sim.autopilot.command_types import Command, Result
from vehicle_sim.autopilot.controller import FlightLimits
from vehicle_sim.autopilot.mission import MissionRules
from vehicle_sim.autopilot.mission_items import GLOBAL_FRAMES, Item, MissionType, check_item
from vehicle_sim.autopilot.navigation import TRANSITIONS, Nav, NavEvent, NavState
from vehicle_sim.autopilot.params import (
    INT8,
    INT16,
    INT32,
    REAL32,
    ParamSpec,
    ParamStore,
    model_specs,
)
from vehicle_sim.autopilot.personality import Mode, Personality
from vehicle_sim.autopilot.reposition import guided_item, guided_reposition
from vehicle_sim.autopilot.setpoint import (
    FORCE_SET,
    IGNORE_AX,
    IGNORE_AY,
    IGNORE_AZ,
    IGNORE_PX,
    IGNORE_PY,
    IGNORE_PZ,
    IGNORE_VX,
    IGNORE_VY,
    IGNORE_VZ,
    SETPOINT_LIMIT,
    RawSetpoint,
    Setpoint,
    SetpointError,
    check_position,
    clamp,
    rotate,
    yaw_fields,
)
from vehicle_sim.autopilot.streams import DEFAULT_INTERVALS_S

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

#: ArduCopter SITL's boot, simulated s: EKF3 starts (two IMUs, two lanes), aligns its tilt and
#: yaw, the GPS gets its fix and the EKF its origin, and after ten seconds of good GPS it uses
#: it (AP_NavEKF3's texts); the pre-arm checks pass from then on.
EKF_START_S, GPS_FIX_S, USING_GPS_S = 1.0, 5.0, 16.0
BOOT_TEXTS: tuple[tuple[float, str], ...] = (
    (EKF_START_S, "EKF3 IMU0 initialised"),
    (EKF_START_S, "EKF3 IMU1 initialised"),
    (EKF_START_S, "AHRS: EKF3 active"),
    (2.0, "EKF3 IMU0 tilt alignment complete"),
    (2.0, "EKF3 IMU1 tilt alignment complete"),
    (3.0, "EKF3 IMU0 MAG0 initial yaw alignment complete"),
    (3.0, "EKF3 IMU1 MAG0 initial yaw alignment complete"),
    (GPS_FIX_S + 1.0, "EKF3 IMU0 origin set"),
    (GPS_FIX_S + 1.0, "EKF3 IMU1 origin set"),
    (GPS_FIX_S + 1.0, "Field Elevation Set: {field_elevation_m:.0f}m"),
    (USING_GPS_S, "EKF3 IMU0 is using GPS"),
    (USING_GPS_S, "EKF3 IMU1 is using GPS"),
)
#: What a Copter channel streams before a ground station asks: HEARTBEAT (and the project's
#: LATCH report, which is no ArduPilot message).
SILENT_INTERVALS_S: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,
}
#: The channels whose SRn_* rates exist (SR0_ GCS link, SR1_ API link).
STREAM_CHANNELS = 2
#: Above this altitude (m) LAND descends at WPNAV_SPEED_DN, below it at LAND_SPEED.
LAND_HIGH_ALT_M = 10.0
FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
    }
)
NAVS: dict[Mode, Nav] = {
    CopterMode.STABILIZE: Nav.MANUAL,
    CopterMode.ACRO: Nav.MANUAL,
    CopterMode.ALT_HOLD: Nav.MANUAL,
    CopterMode.AUTO: Nav.MISSION,
    CopterMode.GUIDED: Nav.GUIDED,
    CopterMode.LOITER: Nav.HOLD,
    CopterMode.RTL: Nav.RTL,
    CopterMode.LAND: Nav.LAND,
    CopterMode.POSHOLD: Nav.HOLD,
    CopterMode.BRAKE: Nav.HOLD,
}
#: Modes it may arm in (AUTO, RTL and LAND refuse: "Mode not armable").
ARMABLE = frozenset(
    {
        CopterMode.STABILIZE,
        CopterMode.ACRO,
        CopterMode.ALT_HOLD,
        CopterMode.GUIDED,
        CopterMode.LOITER,
        CopterMode.POSHOLD,
        CopterMode.BRAKE,
    }
)
#: ArduPilot's mission protocol: an upload item out of sequence is answered
#: MAV_MISSION_INVALID_SEQUENCE (the transfer goes on); seq 0 is home. List sizes are about
#: SITL's storage (not simulated exactly).
MISSION_RULES = MissionRules(
    max_count={MissionType.MISSION: 700, MissionType.FENCE: 84, MissionType.RALLY: 10},
    check=lambda kind, item: check_item(kind, item, GLOBAL_FRAMES),
    nack_bad_sequence=True,
    hidden_items=1,
    periodic_current=False,
)
#: Mission commands with a position (the first of them must be a takeoff, on the ground).
NAV_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF,
                          mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_LOITER_UNLIM,
                          mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_LOITER_TO_ALT})


def stop(ap: Vehicle) -> None:
    """GUIDED without a target: stop where the vehicle can (and hold there)."""
    ap.setpoint = None
    ap.controller.capture(ap.state)


class ArduCopter(Personality):
    kind = AutopilotKind.ARDUPILOT
    name = "ardupilot"
    label = "ArduCopter"
    firmware_version = (4 << 24) | (5 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
    param_bytewise = False
    boot_mode = CopterMode.STABILIZE
    land_mode = CopterMode.LAND
    rtl_mode = CopterMode.RTL
    navs = NAVS
    transitions: ClassVar[Mapping[tuple[NavState, NavEvent], NavState]] = {
        **TRANSITIONS,
        (NavState.TAKEOFF, NavEvent.ALTITUDE_REACHED): NavState.GUIDED,
    }
    refused = Result.FAILED
    stream_intervals_s: ClassVar[Mapping[int, float]] = SILENT_INTERVALS_S
    boot_texts = BOOT_TEXTS
    gps_fix_s = GPS_FIX_S
    position_ready_s = USING_GPS_S
    gps_fix_type = mavlink.GPS_FIX_TYPE_RTK_FIXED  # SITL's GPS: 6, 10 satellites
    gps_satellites = 10
    text_armed = "Arming motors"
    text_disarmed = "Disarming motors"

    def param_specs(self, sysid: int) -> list[ParamSpec]:
        return [
            ParamSpec("SYSID_THISMAV", INT16, sysid, 1, 255, "MAVLink system id (at reboot)"),
            ParamSpec("GUID_TIMEOUT", REAL32, 3.0, 0.1, 5.0,
                      "GUIDED: stop when no velocity/acceleration target for this long (s)"),
            ParamSpec("WPNAV_SPEED", REAL32, 1000.0, 20.0, 2000.0, "Horizontal speed (cm/s)"),
            ParamSpec("WPNAV_SPEED_UP", REAL32, 250.0, 10.0, 1000.0, "Climb speed (cm/s)"),
            ParamSpec("WPNAV_SPEED_DN", REAL32, 150.0, 10.0, 500.0, "Descent speed (cm/s)"),
            ParamSpec("LAND_SPEED", INT16, 50, 30, 200, "Final landing speed (cm/s)"),
            ParamSpec("RTL_ALT", INT32, 1500, 200, 300000, "Return altitude (cm)"),
            ParamSpec("DISARM_DELAY", INT8, 10, 0, 127, "Auto-disarm on the ground (s)"),
            ParamSpec("WPNAV_RADIUS", REAL32, 200.0, 5.0, 1000.0,
                      "Waypoint radius (cm)"),
            ParamSpec("PSC_POSXY_P", REAL32, 1.0, 0.0, 2.0, "Horizontal position P gain (1/s)"),
            ParamSpec("ARMING_CHECK", INT32, 1, 0, 0x7FFFFFFF, "Pre-arm checks (stored only)"),
            ParamSpec("GUID_OPTIONS", INT32, 0, 0, 0xFF,
                      "GUIDED options: bit 3 SET_ATTITUDE_TARGET thrust is thrust, not a "
                      "climb rate (the other bits stored only)"),
            *ardupilot_streams.param_specs(STREAM_CHANNELS),
            *model_specs(),
        ]

    def limits(self, params: ParamStore) -> FlightLimits:
        p = params.get
        wp = p("WPNAV_SPEED") / 100.0
        down = p("WPNAV_SPEED_DN") / 100.0
        up = p("WPNAV_SPEED_UP") / 100.0
        return FlightLimits(
            xy_m_s=wp, cruise_m_s=wp, up_m_s=up, down_m_s=down, xy_gain=p("PSC_POSXY_P"),
            takeoff_up_m_s=up, land_m_s=p("LAND_SPEED") / 100.0, land_high_m_s=down,
            land_high_alt_m=LAND_HIGH_ALT_M, rtl_alt_m=p("RTL_ALT") / 100.0,
        )

    def mission_rules(self) -> MissionRules:
        return MISSION_RULES

    def mission_download(self, ap: Vehicle, kind: MissionType, items: list[Item]) -> list[Item]:
        """ArduPilot keeps home as mission item 0 and sends it in its place."""
        if kind is not MissionType.MISSION:
            return items
        lat, lon, alt = ap.home_geodetic
        home = Item(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL,
                    (0.0, 0.0, 0.0, 0.0), lat, lon, alt)
        return [home, *items[1:]]

    def mission_acceptance(self, ap: Vehicle) -> tuple[float, float]:
        radius = ap.params.get("WPNAV_RADIUS") / 100.0
        return radius, radius

    def mission_reached_text(self, seq: int) -> str | None:
        return f"Reached command #{seq}"

    def mission_return(self, ap: Vehicle) -> None:
        ap.enter(NavState.RTL_CLIMB)  # a return flown in AUTO: the mode stays

    def mission_start(self, ap: Vehicle, cmd: Command) -> Result:
        """MAV_CMD_MISSION_START: AUTO, armed motors only."""
        if not ap.armed or ap.request_mode(CopterMode.AUTO) is not Result.ACCEPTED:
            return Result.FAILED
        return Result.ACCEPTED

    def reposition(self, ap: Vehicle, cmd: Command) -> Result:
        return guided_reposition(ap, cmd, CopterMode.GUIDED)

    def guided_item(self, ap: Vehicle, msg: Any, channel: int) -> bool:
        return guided_item(ap, msg, channel, CopterMode.GUIDED)

    # --- modes -----------------------------------------------------------------------------
    def request_mode(self, ap: Vehicle, mode: Mode) -> Result:
        if mode is CopterMode.AUTO and mode != ap.mode and ap.armed and ap.landed:
            items = ap.mission.lists[MissionType.MISSION][1:]
            first = next((i for i in items if i.command in NAV_COMMANDS), None)
            if first is None or first.command != mavlink.MAV_CMD_NAV_TAKEOFF:
                ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd")
                return Result.FAILED
        return super().request_mode(ap, mode)

    def mode_from_command(self, main: int, sub: int) -> Mode | None:
        return CopterMode.from_number(main)

    def mode_from_custom(self, custom_mode: int) -> Mode | None:
        return CopterMode.from_number(custom_mode)

    def arm_refusal(self, ap: Vehicle) -> str | None:
        """The EKF and GPS first (AP_Arming's "PreArm: " checks), then the mode."""
        if ap.t_s + 1e-9 < EKF_START_S <= self.position_ready_s:
            return "PreArm: AHRS: EKF3 not started"
        if not readiness.gps_fixed(ap):
            return "PreArm: AHRS: Waiting for 3D fix"
        if not readiness.position_ready(ap):
            return "PreArm: Need Position Estimate"
        return None if ap.mode in ARMABLE else "Arm: Mode not armable"

    # --- streams -----------------------------------------------------------------------------
    def request_data_stream(self, ap: Vehicle, channel: int, stream_id: int, rate_hz: float,
                            start: bool) -> None:
        ardupilot_streams.request_data_stream(ap, channel, stream_id, rate_hz, start)

    def param_changed(self, ap: Vehicle, name: str) -> None:
        ardupilot_streams.param_changed(ap, name)

    def takeoff(self, ap: Vehicle, cmd: Command) -> Result:
        if ap.mode is not CopterMode.GUIDED or not ap.armed:
            ap.statustext(mavlink.MAV_SEVERITY_WARNING,
                          "Takeoff: need GUIDED mode and armed motors")
            return Result.FAILED
        if not ap.landed:
            return Result.FAILED
        p7 = cmd.params[6]  # the altitude above the vehicle (m)
        if not (math.isfinite(p7) and 0.0 < p7 < 10_000.0):
            return Result.DENIED
        ap.controller.takeoff_down_m = ap.state.pos_ned_m[2] - p7
        ap.enter(NavState.TAKEOFF)  # a phase of GUIDED: the mode stays
        return Result.ACCEPTED

    # --- setpoints -------------------------------------------------------------------------
    def accepts_setpoints(self, ap: Vehicle) -> bool:
        return ap.mode is CopterMode.GUIDED

    def setpoint_refused(self, ap: Vehicle) -> None:
        stop(ap)  # an unusable target stops the vehicle

    def parse_attitude(self, ap: Vehicle, msg: Any) -> Setpoint:
        return copter_attitude(msg, ap.t_s, ap.params)

    def parse_setpoint(self, raw: RawSetpoint, *, t_s: float, yaw_now_rad: float,
                       pos_now_local_m: tuple[float, float, float]) -> Setpoint:
        frame, mask, pos, vel, acc = raw.frame, raw.type_mask, raw.pos, raw.vel, raw.acc
        if frame not in FRAMES:
            raise SetpointError(f"coordinate frame {frame} unsupported")
        sp = Setpoint(t_s)
        lim = SETPOINT_LIMIT
        pos_ignore = bool(mask & (IGNORE_PX | IGNORE_PY | IGNORE_PZ))
        vel_ignore = bool(mask & (IGNORE_VX | IGNORE_VY | IGNORE_VZ))
        acc_ignore = bool(mask & (IGNORE_AX | IGNORE_AY | IGNORE_AZ)) or bool(mask & FORCE_SET)
        body = frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
        offset = frame != mavlink.MAV_FRAME_LOCAL_NED
        if not pos_ignore:
            if not all(math.isfinite(p) for p in pos):
                raise SetpointError("position must be finite")
            x, y, z = pos
            if body:
                x, y = rotate(x, y, yaw_now_rad)
            if offset:
                now = pos_now_local_m
                x, y, z = x + now[0], y + now[1], z + now[2]
            sp.pos_ne_m = (check_position(x), check_position(y))
            sp.pos_d_m = check_position(z)
        if not vel_ignore:
            if any(math.isnan(v) for v in vel):
                raise SetpointError("velocity must not be NaN")
            v3 = [clamp(v, lim, sp) for v in vel]
            vn, ve = rotate(v3[0], v3[1], yaw_now_rad) if body else (v3[0], v3[1])
            sp.vel_ne_m_s = (vn, ve)
            sp.vel_d_m_s = v3[2]
        if not acc_ignore and pos_ignore:
            if any(math.isnan(a) for a in acc):
                raise SetpointError("acceleration must not be NaN")
            a3 = [clamp(a, lim, sp) for a in acc]
            an, ae = rotate(a3[0], a3[1], yaw_now_rad) if body else (a3[0], a3[1])
            sp.acc_ne_m_s2 = (an, ae)
            sp.acc_d_m_s2 = a3[2]
        if sp.pos_ne_m is None and sp.vel_ne_m_s is None and sp.acc_ne_m_s2 is None:
            raise SetpointError("type_mask leaves no complete position, velocity or acceleration")
        yaw_fields(sp, mask, raw.yaw, raw.yaw_rate)
        return sp

    # --- failsafes -------------------------------------------------------------------------
    def failsafes(self, ap: Vehicle, t_s: float) -> None:
        """GUID_TIMEOUT: a velocity or acceleration target (without a position) lapses; an
        attitude target levels, holding the altitude (mode_guided's angle_control_run)."""
        sp = ap.setpoint
        if (
            ap.mode is CopterMode.GUIDED
            and sp is not None
            and sp.attitude is not None
            and t_s - ap.last_setpoint_s > ap.params.get("GUID_TIMEOUT")
        ):
            yaw = sp.attitude.euler_rad[2] if sp.attitude.euler_rad else ap.state.att_rad[2]
            sp.attitude = level(yaw)
            return
        if (
            ap.mode is CopterMode.GUIDED
            and sp is not None
            and sp.has_velocity_or_accel
            and sp.pos_ne_m is None
            and t_s - ap.last_setpoint_s > ap.params.get("GUID_TIMEOUT")
        ):
            stop(ap)

    def auto_disarm(self, ap: Vehicle, on_ground_s: float) -> str | None:
        landing = ap.nav in (Nav.LAND, Nav.RTL) or ap.nav_state is NavState.MISSION_LAND
        if landing and ap.took_off_since_arming:
            return "Disarming motors"  # at touchdown
        if ap.nav is Nav.TAKEOFF:
            return None
        limit = ap.params.get("DISARM_DELAY")
        return "Disarming motors (auto disarm)" if limit > 0 and on_ground_s >= limit else None


class ArduCopterPreset(ArduCopter):
    """ArduCopter with streams preset (the simulator's usual ones) and its EKF ready at boot."""

    stream_intervals_s: ClassVar[Mapping[int, float]] = DEFAULT_INTERVALS_S
    boot_texts = ()
    gps_fix_s = 0.0
    position_ready_s = 0.0
    gps_fix_type = mavlink.GPS_FIX_TYPE_3D_FIX
    gps_satellites = 12

    def mission_rules(self) -> MissionRules:
        return PRESET_MISSION_RULES


#: The preset's mission rules: MISSION_CURRENT at 1 Hz unasked, like its other streams.
PRESET_MISSION_RULES = dataclasses.replace(MISSION_RULES, periodic_current=True)
