"""Which autopilot a vehicle is, and its flight modes as HEARTBEAT custom_mode numbers.

PX4 modes are (main, sub) pairs, custom_mode = main << 16 | sub << 24, with pymavlink's
PX4_CUSTOM_* numbers (a sub mode only under AUTO); ArduCopter modes are its plain mode numbers
(pymavlink's COPTER_MODE_*). tests/unit/linkwire/test_latch_modes_signing.py checks both
tables against pymavlink's own (`mavutil.px4_map`, `mavutil.mode_mapping_acm`). What a
vehicle does in each mode is the simulator's business (each personality's `navs`,
vehicle_sim/autopilot/px4.py and ardupilot.py), what the station asks for is its own
(gcs/station/profiles/).
"""

from __future__ import annotations

from enum import Enum, IntEnum

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink


class AutopilotKind(Enum):
    """The autopilot a vehicle runs (HEARTBEAT.autopilot), by its command-line name."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @property
    def mav_autopilot(self) -> int:
        if self is AutopilotKind.PX4:
            return int(mavlink.MAV_AUTOPILOT_PX4)
        return int(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)

    @property
    def label(self) -> str:
        return "PX4" if self is AutopilotKind.PX4 else "ArduCopter"

    @classmethod
    def from_heartbeat(cls, autopilot: int) -> AutopilotKind | None:
        for kind in cls:
            if kind.mav_autopilot == autopilot:
                return kind
        return None


def px4_main_sub(custom_mode: int) -> tuple[int, int]:
    """(main mode, sub mode) of a PX4 HEARTBEAT custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


#: PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT (pymavlink has no name for it): PX4 reports its Orbit
#: (NAVIGATION_STATE_ORBIT, entered by MAV_CMD_DO_ORBIT) as POSCTL with this sub mode.
SUB_MODE_POSCTL_ORBIT = 1


class PX4Mode(Enum):
    """PX4 custom modes as (main mode, sub mode); HOLD is AUTO.LOITER."""

    MANUAL = (mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL, 0)
    ALTCTL = (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0)
    POSCTL = (mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, 0)
    ORBIT = (mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, SUB_MODE_POSCTL_ORBIT)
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
        """The mode of a (main, sub) pair: AUTO without a sub mode means Hold (as PX4), and
        outside AUTO an unknown sub mode is the main mode itself."""
        auto = main == mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
        if auto and sub == 0:
            return cls.HOLD
        by_value = {mode.value: mode for mode in cls}
        return by_value.get((main, sub)) or (None if auto else by_value.get((main, 0)))

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> PX4Mode | None:
        return cls.from_main_sub(*px4_main_sub(custom_mode))


class CopterMode(IntEnum):
    """ArduCopter flight modes (HEARTBEAT custom_mode) that this project knows."""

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
