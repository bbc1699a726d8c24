"""Flight modes of the two personalities and the behaviour each one flies.

PX4 modes are (main, sub) custom-mode pairs (HEARTBEAT custom_mode = main << 16 | sub << 24),
named after pymavlink's PX4_CUSTOM_* constants; ArduCopter modes are its plain mode numbers
(pymavlink's COPTER_MODE_*). Both map onto one small set of behaviours (`Nav`) that the
autopilot's controller flies.
"""

from __future__ import annotations

from enum import Enum, IntEnum

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Nav(Enum):
    """What the position controller does."""

    HOLD = "hold"  # hold the position captured at entry (on the ground: stay landed)
    TAKEOFF = "takeoff"  # climb to the takeoff altitude, then hold
    LAND = "land"  # descend at the landing speed, disarm after touchdown
    RTL = "rtl"  # climb to the return altitude, fly home, land
    OFFBOARD = "offboard"  # follow SET_POSITION_TARGET_LOCAL_NED (PX4 offboard)
    GUIDED = "guided"  # follow setpoints the ArduPilot way (GUIDED)
    MANUAL = "manual"  # a stick mode with no sticks: hold altitude, zero horizontal speed


class PX4Mode(Enum):
    """PX4 custom modes as (main mode, sub mode)."""

    MANUAL = (mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL, 0)
    ALTCTL = (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0)
    POSCTL = (mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, 0)
    ACRO = (mavutil.PX4_CUSTOM_MAIN_MODE_ACRO, 0)
    STABILIZED = (mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED, 0)
    OFFBOARD = (mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD, 0)
    READY = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY)
    TAKEOFF = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF)
    HOLD = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER)
    MISSION = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION)
    RTL = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL)
    LAND = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND)

    @property
    def main(self) -> int:
        return int(self.value[0])

    @property
    def sub(self) -> int:
        return int(self.value[1])

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT custom_mode: main mode in bits 16-23, sub mode in bits 24-31."""
        return (self.main << 16) | (self.sub << 24)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> PX4Mode | None:
        """The mode DO_SET_MODE asks for; AUTO without a sub mode means Hold (as PX4)."""
        if main == mavutil.PX4_CUSTOM_MAIN_MODE_AUTO and sub == 0:
            return cls.HOLD
        if main != mavutil.PX4_CUSTOM_MAIN_MODE_AUTO:
            sub = 0
        for mode in cls:
            if mode.value == (main, sub):
                return mode
        return None

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> PX4Mode | None:
        return cls.from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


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


class CopterMode(IntEnum):
    """ArduCopter flight modes (HEARTBEAT custom_mode)."""

    STABILIZE = mavlink.COPTER_MODE_STABILIZE
    ACRO = mavlink.COPTER_MODE_ACRO
    ALT_HOLD = mavlink.COPTER_MODE_ALT_HOLD
    AUTO = mavlink.COPTER_MODE_AUTO
    GUIDED = mavlink.COPTER_MODE_GUIDED
    LOITER = mavlink.COPTER_MODE_LOITER
    RTL = mavlink.COPTER_MODE_RTL
    LAND = mavlink.COPTER_MODE_LAND
    POSHOLD = mavlink.COPTER_MODE_POSHOLD
    BRAKE = mavlink.COPTER_MODE_BRAKE

    @classmethod
    def from_number(cls, number: int) -> CopterMode | None:
        try:
            return cls(number)
        except ValueError:
            return None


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


class Personality(Enum):
    """Which autopilot the vehicle pretends to be."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @property
    def mav_autopilot(self) -> int:
        if self is Personality.PX4:
            return int(mavlink.MAV_AUTOPILOT_PX4)
        return int(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)

    @property
    def label(self) -> str:
        return "PX4" if self is Personality.PX4 else "ArduCopter"
