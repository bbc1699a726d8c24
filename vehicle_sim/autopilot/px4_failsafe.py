"""PX4's failsafes for what failures.py injects (and what happens on its own): position loss,
low battery, ground-station link loss; checked every step while the vehicle runs (px4.py).

As PX4 v1.15's commander and failsafe framework (src/modules/commander/failsafe):
- Position: once the position estimate is invalid (GPS off for EKF2_NOAID_TOUT), a mode that
  needs it cannot run; the fallback chain (Hold -> Return -> Land -> Descend) ends in Descend,
  which PX4 reports as AUTO / LAND. link-sim flies it as Land (holding where it is: the
  simulated estimate does not drift). Offboard with an attitude target needs no position and
  goes on. Modes that need a position are refused meanwhile.
- Arming: a failed check's text, then "Arming denied: Resolve system health failures first".
- Battery: the warning (BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR of the state of charge)
  only worsens while armed; each new level while armed triggers COM_LOW_BAT_ACT (0 warning,
  1 Return, 2 Land, 3 Return at critical and Land at emergency), not for the level the
  vehicle was armed with. Arming is refused from critical on.
- GCS link: COM_DL_LOSS_T after the last ground-station HEARTBEAT the link counts as lost
  ("Connection to ground station lost"); armed, NAV_DLL_ACT (1 Hold, 2 Return, 3 Land,
  5 Terminate, 6 Disarm) applies unless COM_DLL_EXCEPT exempts the mode (bit 0 Mission,
  1 auto modes, 2 Offboard) or the vehicle is landing.
PX4 tells these through its events protocol (with a legacy "Failsafe activated" STATUSTEXT);
link-sim has no events protocol, so each STATUSTEXT here is the event's own text.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import PX4Mode
from vehicle_sim.autopilot.failures import battery_pct
from vehicle_sim.autopilot.navigation import LANDING_STATES, Nav
from vehicle_sim.autopilot.params import INT32, REAL32, ParamSpec

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Mode, Vehicle

NONE, LOW, CRITICAL, EMERGENCY = 0, 1, 2, 3
#: The highest value BAT_LOW_THR (and so any threshold) may take, in percent.
BAT_THR_MAX_PCT = 50.0
HEALTH_FAILURES = "Arming denied: Resolve system health failures first"
#: PX4's names of the modes a lost position refuses (mode_util::nav_state_names).
NEEDS_POSITION: dict[Mode, str] = {
    PX4Mode.HOLD: "Hold", PX4Mode.READY: "Hold", PX4Mode.TAKEOFF: "Takeoff",
    PX4Mode.MISSION: "Mission", PX4Mode.RTL: "Return", PX4Mode.ORBIT: "Orbit",
}
#: COM_DLL_EXCEPT bits: the modes each one exempts.
DLL_EXCEPT_MISSION, DLL_EXCEPT_AUTO, DLL_EXCEPT_OFFBOARD = 1, 2, 4
AUTO_NAVS = frozenset({Nav.HOLD, Nav.TAKEOFF, Nav.LAND, Nav.RTL, Nav.ORBIT})


def param_specs() -> list[ParamSpec]:
    """PX4's parameters of failure injection and of these failsafes."""
    return [
        ParamSpec("SYS_FAILURE_EN", INT32, 0, 0, 1,
                  "Failure injection: 1 allows MAV_CMD_INJECT_FAILURE"),
        ParamSpec("CA_FAILURE_MODE", INT32, 0, 0, 1,
                  "Motor failure handling: 0 ignore (an injected motor stop has no effect), "
                  "1 stop it"),
        ParamSpec("EKF2_NOAID_TOUT", INT32, 5_000_000, 500_000, 10_000_000,
                  "Dead reckoning without GPS before the position is invalid (us)"),
        ParamSpec("COM_LOW_BAT_ACT", INT32, 0, 0, 3,
                  "Battery failsafe: 0 warning, 1 Return, 2 Land, 3 Return at critical, "
                  "Land at emergency"),
        ParamSpec("BAT_LOW_THR", REAL32, 0.15, 0.12, 0.5, "Low battery threshold (norm)"),
        ParamSpec("BAT_CRIT_THR", REAL32, 0.07, 0.05, 0.5, "Critical battery threshold"),
        ParamSpec("BAT_EMERGEN_THR", REAL32, 0.05, 0.03, 0.5, "Emergency battery threshold"),
        ParamSpec("COM_DL_LOSS_T", INT32, 10, 5, 300, "GCS link loss timeout (s)"),
        ParamSpec("COM_DLL_EXCEPT", INT32, 0, 0, 31,
                  "GCS link loss exceptions: 1 Mission, 2 auto modes, 4 Offboard"),
    ]


def noaid_s(ap: Vehicle) -> float:
    return ap.params.get("EKF2_NOAID_TOUT") * 1e-6


def position_lost(ap: Vehicle) -> bool:
    return ap.failures.position_lost(ap.t_s, noaid_s(ap))


def battery_level(ap: Vehicle) -> int:
    p = ap.params.get
    soc = battery_pct(ap) / 100.0
    if soc < p("BAT_EMERGEN_THR"):
        return EMERGENCY
    if soc < p("BAT_CRIT_THR"):
        return CRITICAL
    return LOW if soc < p("BAT_LOW_THR") else NONE


def health_refusal(check: str) -> str:
    """A refused arming as PX4 says it: the failed check, then the commander's summary."""
    return f"{check}\n{HEALTH_FAILURES}"


def arm_refusal(ap: Vehicle) -> str | None:
    """The STATUSTEXTs of an arming these failures refuse: an emergency or critical battery
    (as PX4's battery check prints it), a GPS that is off."""
    level = max(battery_level(ap), ap.failures.battery_warning if ap.armed else NONE)
    if level >= EMERGENCY:
        return health_refusal("Emergency battery level")
    if level >= CRITICAL:
        return health_refusal("Critical battery")
    if ap.failures.gps_off:
        return health_refusal("Navigation error: No valid global position estimate")
    return None


def mode_refusal(ap: Vehicle, mode: Mode) -> str | None:
    """A mode that needs a position while there is none (Commander::printRejectMode)."""
    name = NEEDS_POSITION.get(mode)
    if name is not None and position_lost(ap):
        return f"Switching to {name} is currently not possible"
    return None


def check(ap: Vehicle) -> None:
    """Every step: position, battery, GCS link."""
    f = ap.failures
    if ap.armed and not f.armed_seen:
        f.battery_warning_at_arming = f.battery_warning
    f.armed_seen = ap.armed
    _position(ap)
    _battery(ap)
    _gcs_link(ap)


def _position(ap: Vehicle) -> None:
    f = ap.failures
    if f.gps_off_since_s is None or not position_lost(ap):
        f.position_failsafe = False
        return
    sp = ap.setpoint
    attitude_only = ap.nav is Nav.OFFBOARD and sp is not None and sp.attitude is not None
    if not ap.armed or ap.nav is Nav.LAND or attitude_only:
        return
    f.position_failsafe = True
    ap.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                  "Failsafe activated: Autopilot disengaged, switching to Descend")
    ap.set_mode(PX4Mode.LAND)


def _battery(ap: Vehicle) -> None:
    f = ap.failures
    if f.battery_warning == NONE and battery_pct(ap) >= BAT_THR_MAX_PCT:
        return  # above every threshold BAT_*_THR can have: nothing to check
    level = battery_level(ap)
    if not ap.armed:
        f.battery_warning = level
        return
    if level <= f.battery_warning:
        return
    f.battery_warning = level
    action = int(ap.params.get("COM_LOW_BAT_ACT")) if level > f.battery_warning_at_arming else 0
    if level == LOW or action == 0:
        text = {LOW: "Low battery level, return advised",
                CRITICAL: "Critical battery level, land now",
                EMERGENCY: "Emergency battery level, land immediately"}[level]
        ap.statustext(mavlink.MAV_SEVERITY_EMERGENCY if level == EMERGENCY
                      else mavlink.MAV_SEVERITY_WARNING if level == LOW
                      else mavlink.MAV_SEVERITY_CRITICAL, text)
        return
    cause = "Critical battery level" if level == CRITICAL else "Emergency battery level"
    ret = action == 1 or (action == 3 and level == CRITICAL)
    _switch(ap, cause, PX4Mode.RTL if ret else PX4Mode.LAND)


def _switch(ap: Vehicle, cause: str, mode: PX4Mode) -> None:
    """A failsafe action that switches the mode (not when already on the way down)."""
    if ap.nav is Nav.LAND or ap.nav_state in LANDING_STATES:
        return
    if mode is PX4Mode.RTL and ap.nav is Nav.RTL:
        return
    if mode is PX4Mode.RTL and position_lost(ap):
        mode = PX4Mode.LAND
    name = {PX4Mode.HOLD: "Hold", PX4Mode.RTL: "RTL", PX4Mode.LAND: "Land"}[mode]
    ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"{cause}: switching to {name}")
    ap.set_mode(mode)


def _gcs_link(ap: Vehicle) -> None:
    f = ap.failures
    if f.gcs_heartbeat_s is None:
        return
    lost = ap.t_s - f.gcs_heartbeat_s > ap.params.get("COM_DL_LOSS_T")
    if not lost:
        if f.gcs_lost:
            f.gcs_lost = False
            ap.statustext(mavlink.MAV_SEVERITY_INFO, "GCS connection regained")
        return
    if f.gcs_lost:
        return
    f.gcs_lost = True
    ap.statustext(mavlink.MAV_SEVERITY_INFO, "Connection to ground station lost")
    action = int(ap.params.get("NAV_DLL_ACT"))
    if action == 0 or not ap.armed or _dll_exempt(ap):
        return
    cause = "GCS connection loss"
    if action == 5:
        ap.terminate(f"{cause}: switching to terminate")
    elif action == 6:
        ap.cut_motors(f"{cause}: switching to disarm")
    elif action in (1, 2, 3):
        _switch(ap, cause, {1: PX4Mode.HOLD, 2: PX4Mode.RTL, 3: PX4Mode.LAND}[action])


def _dll_exempt(ap: Vehicle) -> bool:
    mask = int(ap.params.get("COM_DLL_EXCEPT"))
    nav = ap.nav
    return bool(
        (nav is Nav.MISSION and mask & DLL_EXCEPT_MISSION)
        or (nav in AUTO_NAVS and mask & DLL_EXCEPT_AUTO)
        or (nav is Nav.OFFBOARD and mask & DLL_EXCEPT_OFFBOARD)
    )
