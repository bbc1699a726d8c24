"""What differs between PX4 and ArduCopter for this mission: modes and setpoint masks.

Facts from ../shared/design/MAVLINK-FACTS.md (checked at the PX4, ArduPilot and MAVSDK
sources): PX4 custom_mode = main << 16 | sub << 24; ArduCopter modes are plain numbers; PX4
takes "velocity xy + position z" (mask 3555), ArduCopter only all-or-nothing groups, so it gets
full 3-D velocity (mask 3527) with vz from the altitude error.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_IGNORE = {
    "x": mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE,
    "y": mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE,
    "z": mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE,
    "vz": mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE,
    "ax": mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE,
    "ay": mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE,
    "az": mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE,
    "yaw": mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE,
    "yaw_rate": mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
}
ACCEL_AND_YAW = ("ax", "ay", "az", "yaw", "yaw_rate")
#: PX4: velocity north/east, position down (hold the altitude), no yaw: 3555.
MASK_VEL_XY_POS_Z = sum(_IGNORE[k] for k in ("x", "y", "vz", *ACCEL_AND_YAW))
#: ArduCopter: velocity only, no yaw: 3527.
MASK_VEL_ONLY = sum(_IGNORE[k] for k in ("x", "y", "z", *ACCEL_AND_YAW))


class Px4MainMode(enum.IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class Px4AutoSubMode(enum.IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class CopterMode(enum.IntEnum):
    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


class Autopilot(enum.Enum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @classmethod
    def from_heartbeat(cls, autopilot: int) -> Autopilot | None:
        if autopilot == mavlink.MAV_AUTOPILOT_PX4:
            return cls.PX4
        if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return cls.ARDUPILOT
        return None


@dataclass(frozen=True)
class ModeRequest:
    """DO_SET_MODE parameters (param1 = custom-mode flag)."""

    custom_main: int
    custom_sub: int = 0


def px4_mode(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    if autopilot is Autopilot.PX4:
        main, sub = px4_mode(custom_mode)
        if main == Px4MainMode.AUTO:
            try:
                return "HOLD" if sub == Px4AutoSubMode.LOITER else Px4AutoSubMode(sub).name
            except ValueError:
                return f"AUTO.{sub}"
        try:
            return Px4MainMode(main).name
        except ValueError:
            return f"MODE.{main}"
    try:
        return CopterMode(custom_mode).name
    except ValueError:
        return f"MODE.{custom_mode}"


def offboard_mode(autopilot: Autopilot) -> ModeRequest:
    """The mode in which the vehicle follows streamed setpoints."""
    if autopilot is Autopilot.PX4:
        return ModeRequest(Px4MainMode.OFFBOARD)
    return ModeRequest(CopterMode.GUIDED)


def hold_mode(autopilot: Autopilot) -> ModeRequest:
    """Hold position where it is (PX4 Hold, ArduCopter LOITER)."""
    if autopilot is Autopilot.PX4:
        return ModeRequest(Px4MainMode.AUTO, Px4AutoSubMode.LOITER)
    return ModeRequest(CopterMode.LOITER)


def is_offboard(autopilot: Autopilot, custom_mode: int) -> bool:
    if autopilot is Autopilot.PX4:
        return px4_mode(custom_mode)[0] == Px4MainMode.OFFBOARD
    return custom_mode == CopterMode.GUIDED


def is_hold(autopilot: Autopilot, custom_mode: int) -> bool:
    if autopilot is Autopilot.PX4:
        return px4_mode(custom_mode) == (Px4MainMode.AUTO, Px4AutoSubMode.LOITER)
    return custom_mode in (CopterMode.LOITER, CopterMode.BRAKE)
