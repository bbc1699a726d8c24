"""How long after boot the vehicle's estimator and GPS are ready, and what it says meanwhile.

A personality sets the times (simulated seconds after boot) and the STATUSTEXTs of its boot:
PX4 here is ready at once; ArduCopter SITL's EKF3 starts, aligns, gets its GPS fix and its
origin, and only then uses GPS (ardupilot.py). Until `gps_fix_s` GPS_RAW_INT reports no fix
and SYS_STATUS no GPS health; until `position_ready_s` the personality refuses to arm (and
the SYS_STATUS pre-arm bit stays clear). The boot texts go out at their times, on every
channel, whether or not a ground station listens yet (as a real autopilot's do). The
progress itself is `state.Readiness`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle


def step(ap: Vehicle) -> None:
    """Send the boot texts that are due."""
    texts = ap.personality.boot_texts
    r = ap.readiness
    while r.texts_sent < len(texts) and ap.t_s + 1e-9 >= texts[r.texts_sent][0]:
        text = texts[r.texts_sent][1].format(field_elevation_m=ap.home_geodetic[2])
        ap.statustext(mavlink.MAV_SEVERITY_INFO, text)
        r.texts_sent += 1


def gps_fixed(ap: Vehicle) -> bool:
    """Whether the GPS has its fix (not before the personality's time, not while failed)."""
    return not ap.failures.gps_off and ap.t_s + 1e-9 >= ap.personality.gps_fix_s


def position_ready(ap: Vehicle) -> bool:
    """Whether the estimator uses the GPS: a position to arm and fly on."""
    return ap.t_s + 1e-9 >= ap.personality.position_ready_s
