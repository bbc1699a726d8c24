"""Where PX4's takeoff ends, and what it says (PX4 v1.15's navigator, takeoff.cpp).

NAV_TAKEOFF's param7 is the altitude AMSL; NaN (MAVSDK's takeoff, a switch to Takeoff mode)
means the current altitude plus MIS_TAKEOFF_ALT, said as "Using default takeoff altitude:
2.5 m". MIS_TAKEOFF_ALT is a default since PX4 1.14, not a minimum (PX4 1.13 and older raised
a lower param7 to it with "Using minimum takeoff altitude: 2.50 m"): a param7 above the
vehicle is flown to even when it is lower than that; one below it is "Already higher than
takeoff altitude" and the vehicle does not descend (on the ground: it stays there).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle


def px4_takeoff_down_m(ap: Vehicle, alt_amsl_m: float) -> float:
    """The world NED down the takeoff climbs to, for a param7 (NaN: the default), with PX4's
    STATUSTEXTs."""
    alt_now = ap.world.geodetic(ap.row)[2]
    if math.isfinite(alt_amsl_m):
        target = alt_amsl_m
    else:
        default = ap.params.get("MIS_TAKEOFF_ALT")
        target = alt_now + default
        ap.statustext(mavlink.MAV_SEVERITY_INFO, f"Using default takeoff altitude: {default:.1f} m")
    if target < alt_now:
        target = alt_now
        ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude")
    return ap.state.pos_ned_m[2] - (target - alt_now)
