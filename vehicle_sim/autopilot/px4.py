"""The PX4 personality (v1.15 rules, as PX4 SITL without RC).

Modes are PX4's (main, sub) pairs; it boots in Hold. Without manual control input (SITL here
has no RC, COM_RC_IN_MODE = 4) the stick modes are refused, and Mission without a mission;
it arms in Hold, Takeoff, Ready, Mission and Offboard (with a setpoint stream).
NAV_TAKEOFF switches to Takeoff at any time (param7 is AMSL; NaN: MIS_TAKEOFF_ALT above the
vehicle; below it: no climb, takeoff.py); a takeoff ends in Hold.

Offboard: setpoints may stream in any mode; Offboard is entered (and armed in) only while they
stream (the last one at most min(COM_OF_LOSS_T, 0.5 s) old: PX4's check within COM_OF_LOSS_T
and its "> 2 Hz" rule). Each axis group of a setpoint is read on its own: horizontal position,
velocity or acceleration (x and y together), the same for z, position + velocity as position
with a feed-forward; frames LOCAL_NED and BODY_NED (velocity and acceleration rotated by the
heading); FORCE is refused. When the stream stops for COM_OF_LOSS_T it fails safe per
COM_OBL_RC_ACT. SET_ATTITUDE_TARGET (attitude.py) streams and is followed in Offboard the
same way (attitude, body rates, collective thrust). It auto-disarms COM_DISARM_LAND after a
landing, COM_DISARM_PRFLT after arming without a takeoff.

Missions (mission_flight.py): waypoints within NAV_ACC_RAD (or the item's param2) and
NAV_MC_ALT_RAD; on the ground the vehicle first climbs to the item's altitude (at least
MIS_TAKEOFF_ALT); a NAV_RETURN_TO_LAUNCH item switches to Return; MAV_CMD_MISSION_START
switches to Mission and arms. MAV_CMD_DO_ORBIT switches to Orbit (orbit.py). Geofence:
leaving the fence (an inclusion area, or into an
exclusion area) while flying triggers GF_ACTION (default Hold). MAV_CMD_INJECT_FAILURE
(failures.py, with SYS_FAILURE_EN) and the failsafes it exercises (px4_failsafe.py): GPS loss,
battery, GCS link loss (NAV_DLL_ACT).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from enum import IntEnum
from typing import TYPE_CHECKING, Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, PX4Mode, px4_main_sub
from vehicle_sim.autopilot import px4_failsafe
from vehicle_sim.autopilot.attitude import px4_attitude
from vehicle_sim.autopilot.command_types import Command, Result
from vehicle_sim.autopilot.controller import FlightLimits
from vehicle_sim.autopilot.failures import px4_inject
from vehicle_sim.autopilot.mission import MissionRules
from vehicle_sim.autopilot.mission_items import GLOBAL_FRAMES, MissionType, check_item
from vehicle_sim.autopilot.navigation import (
    LANDING_STATES,
    TRANSITIONS,
    Nav,
    NavEvent,
    NavState,
)
from vehicle_sim.autopilot.orbit import default_orbit, px4_orbit
from vehicle_sim.autopilot.params import INT32, REAL32, ParamSpec, ParamStore, model_specs
from vehicle_sim.autopilot.personality import Mode, Personality
from vehicle_sim.autopilot.reposition import px4_reposition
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
from vehicle_sim.autopilot.takeoff import px4_takeoff_down_m

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

#: Setpoints must beat this gap (s) to count as a stream: PX4's "> 2 Hz".
OFFBOARD_MIN_RATE_GAP_S = 0.5
#: COM_RC_IN_MODE value "no manual control input needed".
RC_NOT_NEEDED = 4
FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED})
NAVS: dict[Mode, Nav] = {
    PX4Mode.MANUAL: Nav.MANUAL,
    PX4Mode.ALTCTL: Nav.MANUAL,
    PX4Mode.POSCTL: Nav.MANUAL,
    PX4Mode.ACRO: Nav.MANUAL,
    PX4Mode.STABILIZED: Nav.MANUAL,
    PX4Mode.OFFBOARD: Nav.OFFBOARD,
    PX4Mode.READY: Nav.HOLD,
    PX4Mode.TAKEOFF: Nav.TAKEOFF,
    PX4Mode.HOLD: Nav.HOLD,
    PX4Mode.MISSION: Nav.MISSION,
    PX4Mode.RTL: Nav.RTL,
    PX4Mode.LAND: Nav.LAND,
    PX4Mode.ORBIT: Nav.ORBIT,
}
#: Modes that need manual control input (refused: a SITL vehicle has no RC).
MANUAL_MODES = frozenset(
    {PX4Mode.MANUAL, PX4Mode.ALTCTL, PX4Mode.POSCTL, PX4Mode.ACRO, PX4Mode.STABILIZED}
)
#: Modes it arms in (the manual ones need RC; Land and Return refuse).
ARMABLE = frozenset(
    {PX4Mode.HOLD, PX4Mode.TAKEOFF, PX4Mode.READY, PX4Mode.OFFBOARD, PX4Mode.MISSION}
)
#: PX4 SITL's list sizes (CONFIG_NUM_MISSION_ITMES_SUPPORTED=10000; dataman's 64 fence and 32
#: safe-point slots, the first of each holding the list's stats).
MISSION_RULES = MissionRules(
    max_count={MissionType.MISSION: 10000, MissionType.FENCE: 63, MissionType.RALLY: 31},
    check=lambda kind, item: check_item(kind, item, GLOBAL_FRAMES),
)


class OffboardLossAction(IntEnum):
    """COM_OBL_RC_ACT: what to do when offboard setpoints stop (PX4's numbering)."""

    POSITION = 0
    ALTITUDE = 1
    MANUAL = 2
    RETURN = 3
    LAND = 4
    HOLD = 5
    TERMINATE = 6
    DISARM = 7


#: The mode each offboard-loss action switches to, and its STATUSTEXT name. Without RC the
#: Position, Altitude and Manual fallbacks are Hold, as on PX4. TERMINATE and DISARM (absent
#: here) both disarm at once (docs/mavlink.md).
LOSS_FALLBACK: Mapping[OffboardLossAction, tuple[PX4Mode, str]] = {
    OffboardLossAction.POSITION: (PX4Mode.HOLD, "Hold"),
    OffboardLossAction.ALTITUDE: (PX4Mode.HOLD, "Hold"),
    OffboardLossAction.MANUAL: (PX4Mode.HOLD, "Hold"),
    OffboardLossAction.RETURN: (PX4Mode.RTL, "Return"),
    OffboardLossAction.LAND: (PX4Mode.LAND, "Land"),
    OffboardLossAction.HOLD: (PX4Mode.HOLD, "Hold"),
}


class GeofenceAction(IntEnum):
    """GF_ACTION: what a geofence breach does (PX4's numbering)."""

    NONE = 0
    WARNING = 1
    HOLD = 2
    RETURN = 3
    TERMINATE = 4
    LAND = 5


#: The mode of each geofence action that switches one, and its STATUSTEXT name.
FENCE_FALLBACK: Mapping[GeofenceAction, tuple[PX4Mode, str]] = {
    GeofenceAction.HOLD: (PX4Mode.HOLD, "Hold"),
    GeofenceAction.RETURN: (PX4Mode.RTL, "Return"),
    GeofenceAction.LAND: (PX4Mode.LAND, "Land"),
}


def offboard_signal_ok(ap: Vehicle) -> bool:
    """PX4's offboard signal check (OffboardChecks): a setpoint within COM_OF_LOSS_T (and,
    here, within the 0.5 s that a > 2 Hz stream needs), and for position or velocity
    setpoints a valid position estimate (an attitude setpoint needs none)."""
    age = ap.t_s - ap.last_setpoint_s
    if age > min(ap.params.get("COM_OF_LOSS_T"), OFFBOARD_MIN_RATE_GAP_S) + 1e-9:
        return False
    sp = ap.setpoint
    attitude_only = sp is not None and sp.attitude is not None
    return attitude_only or not px4_failsafe.position_lost(ap)


class PX4(Personality):
    kind = AutopilotKind.PX4
    name = "px4"
    label = "PX4"
    firmware_version = (1 << 24) | (15 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
    param_bytewise = True
    boot_mode = PX4Mode.HOLD
    land_mode = PX4Mode.LAND
    rtl_mode = PX4Mode.RTL
    navs = NAVS
    transitions: ClassVar[Mapping[tuple[NavState, NavEvent], NavState]] = {
        **TRANSITIONS,
        (NavState.TAKEOFF, NavEvent.ALTITUDE_REACHED): NavState.HOLD,
    }
    modes_after: ClassVar[Mapping[Nav, Mode]] = {Nav.HOLD: PX4Mode.HOLD}
    guided_mode_flags = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    refused = Result.DENIED
    text_armed = "Armed by external command"
    text_disarmed = "Disarmed by external command"

    def param_specs(self, sysid: int) -> list[ParamSpec]:
        return [
            ParamSpec("MAV_SYS_ID", INT32, sysid, 1, 250, "MAVLink system id (applies at reboot)"),
            ParamSpec("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 80.0, "Takeoff altitude (m)"),
            ParamSpec("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "Offboard loss timeout (s)"),
            ParamSpec("COM_OBL_RC_ACT", INT32, OffboardLossAction.POSITION, 0, 7,
                      "Offboard loss action: 0 Position (Hold without RC), 1 Altitude (Hold), "
                      "2 Manual (Hold), 3 Return, 4 Land, 5 Hold, 6/7 Disarm"),
            ParamSpec("COM_DISARM_LAND", REAL32, 2.0, -1.0, 20.0,
                      "Auto-disarm after landing (s)"),
            ParamSpec("COM_DISARM_PRFLT", REAL32, 10.0, -1.0, 30.0,
                      "Auto-disarm when armed without takeoff (s)"),
            ParamSpec("COM_RC_IN_MODE", INT32, RC_NOT_NEEDED, 0, 4,
                      "Manual control input: 4 = none needed (SITL here has no RC)"),
            ParamSpec("NAV_RCL_ACT", INT32, 0, 0, 6, "RC loss action (stored only)"),
            ParamSpec("NAV_DLL_ACT", INT32, 0, 0, 6,
                      "GCS link loss action: 0 none, 1 Hold, 2 Return, 3 Land, 5 Terminate, "
                      "6 Disarm"),
            ParamSpec("COM_RCL_EXCEPT", INT32, 4, 0, 7, "RC loss exceptions (stored only)"),
            ParamSpec("MPC_XY_VEL_MAX", REAL32, 12.0, 0.0, 20.0, "Horizontal speed limit (m/s)"),
            ParamSpec("MPC_XY_CRUISE", REAL32, 5.0, 0.0, 20.0, "Horizontal speed in auto modes"),
            ParamSpec("MPC_XY_P", REAL32, 0.95, 0.0, 2.0, "Horizontal position P gain (1/s)"),
            ParamSpec("MPC_Z_VEL_MAX_UP", REAL32, 3.0, 0.5, 8.0, "Climb speed limit (m/s)"),
            ParamSpec("MPC_Z_VEL_MAX_DN", REAL32, 1.5, 0.5, 4.0, "Descent speed limit (m/s)"),
            ParamSpec("MPC_TKO_SPEED", REAL32, 1.5, 0.1, 5.0, "Takeoff climb speed (m/s)"),
            ParamSpec("MPC_LAND_SPEED", REAL32, 0.7, 0.1, 3.0, "Landing descent speed (m/s)"),
            ParamSpec("MPC_LAND_ALT1", REAL32, 10.0, 0.0, 122.0,
                      "Landing: above this altitude descend at MPC_Z_VEL_MAX_DN (m)"),
            ParamSpec("RTL_RETURN_ALT", REAL32, 60.0, 0.0, 150.0, "Return altitude (m)"),
            ParamSpec("NAV_ACC_RAD", REAL32, 2.0, 0.05, 200.0,
                      "Waypoint acceptance radius (m; a multicopter's default)"),
            ParamSpec("NAV_MC_ALT_RAD", REAL32, 0.8, 0.05, 200.0,
                      "Waypoint altitude acceptance (m)"),
            ParamSpec("MC_ORBIT_RAD_MAX", REAL32, 1000.0, 1.0, 10000.0, "Orbit radius limit (m)"),
            ParamSpec("MC_ORBIT_YAW_MOD", INT32, 0, 0, 4,
                      "Orbit yaw: 0 to the centre, 1 initial heading, 2 uncontrolled, "
                      "3 tangent, 4 RC"),
            ParamSpec("GF_ACTION", INT32, GeofenceAction.HOLD, 0, 5,
                      "Geofence breach: 0 none, 1 warning, 2 Hold, 3 Return, 4 Terminate, "
                      "5 Land"),
            *px4_failsafe.param_specs(),
            *model_specs(),
        ]

    def limits(self, params: ParamStore) -> FlightLimits:
        p = params.get
        up = p("MPC_Z_VEL_MAX_UP")
        land = p("MPC_LAND_SPEED")
        return FlightLimits(
            xy_m_s=p("MPC_XY_VEL_MAX"), cruise_m_s=p("MPC_XY_CRUISE"), up_m_s=up,
            down_m_s=p("MPC_Z_VEL_MAX_DN"), xy_gain=p("MPC_XY_P"),
            takeoff_up_m_s=min(up, p("MPC_TKO_SPEED")), land_m_s=land,
            # PX4 lands at the descent limit high up and slows to MPC_LAND_SPEED between
            # MPC_LAND_ALT1 and MPC_LAND_ALT2; here the step is at ALT1
            land_high_m_s=max(land, p("MPC_Z_VEL_MAX_DN")), land_high_alt_m=p("MPC_LAND_ALT1"),
            rtl_alt_m=p("RTL_RETURN_ALT"),
        )

    def mission_rules(self) -> MissionRules:
        return MISSION_RULES

    # --- modes -----------------------------------------------------------------------------
    def mode_from_command(self, main: int, sub: int) -> Mode | None:
        return PX4Mode.from_main_sub(main, sub)

    def mode_from_custom(self, custom_mode: int) -> Mode | None:
        return self.mode_from_command(*px4_main_sub(custom_mode))

    def request_mode(self, ap: Vehicle, mode: Mode) -> Result:
        if mode == ap.mode and mode is not PX4Mode.TAKEOFF:  # Takeoff again: climb again
            return Result.ACCEPTED
        refusal = self._mode_refusal(ap, mode)
        if refusal is not None:
            ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, refusal)
            return Result.DENIED
        if mode is PX4Mode.TAKEOFF:
            ap.controller.takeoff_down_m = px4_takeoff_down_m(ap, math.nan)
        ap.set_mode(mode)
        if mode is PX4Mode.ORBIT:
            ap.controller.orbit = default_orbit(ap)
        return Result.ACCEPTED

    def _mode_refusal(self, ap: Vehicle, mode: Mode) -> str | None:
        if mode in MANUAL_MODES and int(ap.params.get("COM_RC_IN_MODE")) == RC_NOT_NEEDED:
            return "Switching to this mode is not possible: no manual control"
        if mode is PX4Mode.OFFBOARD and not offboard_signal_ok(ap):
            return "Switching to Offboard is currently not possible"
        if mode is PX4Mode.MISSION and not ap.mission.lists[MissionType.MISSION]:
            return "Switching to Mission is currently not possible"
        return px4_failsafe.mode_refusal(ap, mode)

    def arm_refusal(self, ap: Vehicle) -> str | None:
        failure = px4_failsafe.arm_refusal(ap)
        if failure is not None:
            return failure
        if int(ap.params.get("COM_RC_IN_MODE")) != RC_NOT_NEEDED:
            return "Preflight Fail: No manual control input"
        if ap.mode is PX4Mode.OFFBOARD and not offboard_signal_ok(ap):
            return px4_failsafe.health_refusal("No offboard signal")
        if ap.mode not in ARMABLE:
            return px4_failsafe.health_refusal("Mode not suitable for arming")
        return None

    def takeoff(self, ap: Vehicle, cmd: Command) -> Result:
        ap.controller.takeoff_down_m = px4_takeoff_down_m(ap, cmd.params[6])
        ap.set_mode(PX4Mode.TAKEOFF)
        return Result.ACCEPTED

    # --- missions and the geofence -----------------------------------------------------------
    def mission_acceptance(self, ap: Vehicle) -> tuple[float, float]:
        return ap.params.get("NAV_ACC_RAD"), ap.params.get("NAV_MC_ALT_RAD")

    def mission_climb_down(self, ap: Vehicle, item_down_m: float) -> float:
        return min(item_down_m, ap.home_ned_m[2] - ap.params.get("MIS_TAKEOFF_ALT"))

    def mission_finished_text(self, ap: Vehicle) -> str | None:
        return "Mission finished, landed" if ap.landed else "Mission finished, loitering"

    def mission_start(self, ap: Vehicle, cmd: Command) -> Result:
        """MAV_CMD_MISSION_START: param1 the first item; switch to Mission and arm."""
        items = ap.mission.lists[MissionType.MISSION]
        if not items:
            ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Mission start denied! No valid mission")
            return Result.UNSUPPORTED  # as PX4's commander answers it
        first = cmd.params[0]
        if math.isfinite(first) and 0 <= first < len(items):
            ap.mission.set_current_checked(int(first))
        if ap.request_mode(PX4Mode.MISSION) is not Result.ACCEPTED:
            return Result.TEMPORARILY_REJECTED
        if ap.arm(False) is not Result.ACCEPTED:
            return Result.TEMPORARILY_REJECTED
        return Result.ACCEPTED

    def fence_check(self, ap: Vehicle) -> None:
        """A breach (entering it, in flight) triggers GF_ACTION once; back inside re-arms it."""
        if ap.fence.empty or ap.landed:
            return
        s = ap.state.pos_ned_m
        inside = ap.fence.allows((s[0], s[1]))
        if inside or ap.fence_breached:
            ap.fence_breached = not inside
            return
        ap.fence_breached = True
        action = GeofenceAction(int(ap.params.get("GF_ACTION")))
        if action is GeofenceAction.NONE:
            return
        if action is GeofenceAction.TERMINATE:
            ap.terminate("Failsafe: geofence breached, terminating")
            return
        fallback = FENCE_FALLBACK.get(action)
        if fallback is None:
            ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Geofence breached")
            return
        mode, name = fallback
        if ap.nav in (Nav.RTL, Nav.LAND) or ap.nav_state in LANDING_STATES:
            return  # already on its way down: a breach does not interrupt that
        ap.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                      f"Failsafe: geofence breached, {name} activated")
        ap.set_mode(mode)

    def reposition(self, ap: Vehicle, cmd: Command) -> Result:
        return px4_reposition(ap, cmd, PX4Mode.HOLD)

    def orbit(self, ap: Vehicle, cmd: Command) -> Result:
        return px4_orbit(ap, cmd, PX4Mode.ORBIT)

    # --- setpoints -------------------------------------------------------------------------
    def parse_setpoint(self, raw: RawSetpoint, *, t_s: float, yaw_now_rad: float,
                       pos_now_local_m: tuple[float, float, float]) -> Setpoint:
        frame, mask, pos, vel, acc = raw.frame, raw.type_mask, raw.pos, raw.vel, raw.acc
        if frame not in FRAMES:
            raise SetpointError(f"coordinate frame {frame} unsupported")
        if mask & FORCE_SET:
            raise SetpointError("force setpoints unsupported")
        sp = Setpoint(t_s)
        lim = SETPOINT_LIMIT

        def used(bit: int, value: float) -> bool:
            return not mask & bit and not math.isnan(value)

        px, py = used(IGNORE_PX, pos[0]), used(IGNORE_PY, pos[1])
        vx, vy = used(IGNORE_VX, vel[0]), used(IGNORE_VY, vel[1])
        ax, ay = used(IGNORE_AX, acc[0]), used(IGNORE_AY, acc[1])
        if px != py or vx != vy or ax != ay:
            raise SetpointError("x and y must be set together")
        body = frame == mavlink.MAV_FRAME_BODY_NED
        if px:
            if body:
                raise SetpointError("position in MAV_FRAME_BODY_NED unsupported")
            sp.pos_ne_m = (check_position(pos[0]), check_position(pos[1]))
        if vx:
            v = (clamp(vel[0], lim, sp), clamp(vel[1], lim, sp))
            sp.vel_ne_m_s = rotate(v[0], v[1], yaw_now_rad) if body else v
        if ax and not px and not vx:
            a = (clamp(acc[0], lim, sp), clamp(acc[1], lim, sp))
            sp.acc_ne_m_s2 = rotate(a[0], a[1], yaw_now_rad) if body else a
        if used(IGNORE_PZ, pos[2]):
            if body:
                raise SetpointError("position in MAV_FRAME_BODY_NED unsupported")
            sp.pos_d_m = check_position(pos[2])
        if used(IGNORE_VZ, vel[2]):
            sp.vel_d_m_s = clamp(vel[2], lim, sp)
        if used(IGNORE_AZ, acc[2]) and sp.pos_d_m is None and sp.vel_d_m_s is None:
            sp.acc_d_m_s2 = clamp(acc[2], lim, sp)
        if (
            sp.pos_ne_m is None
            and sp.vel_ne_m_s is None
            and sp.acc_ne_m_s2 is None
            and sp.pos_d_m is None
            and sp.vel_d_m_s is None
            and sp.acc_d_m_s2 is None
        ):
            raise SetpointError("no axis is controlled")
        yaw_fields(sp, mask, raw.yaw, raw.yaw_rate)
        return sp

    def parse_attitude(self, ap: Vehicle, msg: Any) -> Setpoint:
        return px4_attitude(msg, ap.t_s)

    # --- failsafes -------------------------------------------------------------------------
    def inject_failure(self, ap: Vehicle, cmd: Command) -> Result:
        return px4_inject(ap, cmd)

    def failsafes(self, ap: Vehicle, t_s: float) -> None:
        """Position, battery and GCS link (px4_failsafe.py), then offboard loss: no setpoint
        for COM_OF_LOSS_T in Offboard."""
        px4_failsafe.check(ap)
        if ap.mode is not PX4Mode.OFFBOARD:
            return
        if t_s - ap.last_setpoint_s <= ap.params.get("COM_OF_LOSS_T"):
            return
        action = OffboardLossAction(int(ap.params.get("COM_OBL_RC_ACT")))
        fallback = LOSS_FALLBACK.get(action)
        if fallback is None:  # TERMINATE, DISARM
            ap.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                          "Failsafe: offboard signal lost, disarming")
            ap.set_mode(PX4Mode.HOLD)
            ap.cut_motors("Failsafe: motors stopped")
            return
        mode, name = fallback
        ap.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                      f"Failsafe: offboard signal lost, {name} activated")
        ap.set_mode(mode)

    def auto_disarm(self, ap: Vehicle, on_ground_s: float) -> str | None:
        if ap.took_off_since_arming:
            limit = ap.params.get("COM_DISARM_LAND")
            text = "Disarmed by landing"
        else:
            limit = ap.params.get("COM_DISARM_PRFLT")
            text = "Disarmed by auto preflight disarming"
        nav = ap.nav
        if nav is Nav.TAKEOFF or (nav in (Nav.OFFBOARD, Nav.MISSION)
                                  and ap.controller.climb_asked(ap.state)):
            return None
        return text if limit > 0 and on_ground_s >= limit else None
