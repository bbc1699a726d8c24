"""The behaviour each flight mode of the two personalities flies.

The mode tables themselves (PX4's (main, sub) pairs, ArduCopter's numbers) are the wire
contract, in linkwire/modes.py. Both map onto one small set of behaviours (`Nav`) that the
autopilot's controller flies.
"""

from __future__ import annotations

from enum import Enum

from linkwire.modes import CopterMode, PX4Mode


class Nav(Enum):
    """What the position controller does."""

    HOLD = "hold"  # hold the position captured at entry (on the ground: stay landed)
    TAKEOFF = "takeoff"  # climb to the takeoff altitude, then hold
    LAND = "land"  # descend at the landing speed, disarm after touchdown
    RTL = "rtl"  # climb to the return altitude, fly home, land
    OFFBOARD = "offboard"  # follow SET_POSITION_TARGET_LOCAL_NED (PX4 offboard)
    GUIDED = "guided"  # follow setpoints the ArduPilot way (GUIDED)
    MANUAL = "manual"  # a stick mode with no sticks: hold altitude, zero horizontal speed


PX4_NAV: dict[PX4Mode, Nav] = {
    PX4Mode.MANUAL: Nav.MANUAL,
    PX4Mode.ALTCTL: Nav.MANUAL,
    PX4Mode.POSCTL: Nav.MANUAL,
    PX4Mode.ACRO: Nav.MANUAL,
    PX4Mode.STABILIZED: Nav.MANUAL,
    PX4Mode.OFFBOARD: Nav.OFFBOARD,
    PX4Mode.READY: Nav.HOLD,
    PX4Mode.TAKEOFF: Nav.TAKEOFF,
    PX4Mode.HOLD: Nav.HOLD,
    PX4Mode.MISSION: Nav.HOLD,
    PX4Mode.RTL: Nav.RTL,
    PX4Mode.LAND: Nav.LAND,
}

#: PX4 modes that need manual control input (refused here: a SITL vehicle has no RC).
PX4_MANUAL_MODES = frozenset(
    {PX4Mode.MANUAL, PX4Mode.ALTCTL, PX4Mode.POSCTL, PX4Mode.ACRO, PX4Mode.STABILIZED}
)


COPTER_NAV: dict[CopterMode, Nav] = {
    CopterMode.STABILIZE: Nav.MANUAL,
    CopterMode.ACRO: Nav.MANUAL,
    CopterMode.ALT_HOLD: Nav.MANUAL,
    CopterMode.AUTO: Nav.HOLD,
    CopterMode.GUIDED: Nav.GUIDED,
    CopterMode.LOITER: Nav.HOLD,
    CopterMode.RTL: Nav.RTL,
    CopterMode.LAND: Nav.LAND,
    CopterMode.POSHOLD: Nav.HOLD,
    CopterMode.BRAKE: Nav.HOLD,
}

#: ArduCopter modes it may arm in (AUTO, RTL and LAND refuse: "Mode not armable").
COPTER_ARMABLE = frozenset(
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

