"""The station's profile of one autopilot firmware: everything the ground station does
differently for it, behind one interface (`Profile`), so that no station code branches on the
firmware. One module implements it per firmware (`px4.py`, `ardupilot.py`); `registry.py` maps
each `AutopilotKind` to its profile. The facts behind each are in docs/mavlink-facts.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind

#: SET_POSITION_TARGET_LOCAL_NED's ignore bit of each axis.
IGNORE_BIT = {
    "x": mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE,
    "y": mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE,
    "z": mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE,
    "vx": mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE,
    "vy": mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE,
    "vz": mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE,
    "ax": mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE,
    "ay": mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE,
    "az": mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE,
    "yaw": mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE,
    "yaw_rate": mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
}
#: The axes no mission setpoint uses: acceleration and yaw.
ACCEL_AND_YAW = ("ax", "ay", "az", "yaw", "yaw_rate")


def ignore_mask(*axes: str) -> int:
    """The type_mask that ignores these axes (names of IGNORE_BIT)."""
    return sum(IGNORE_BIT[axis] for axis in axes)


@dataclass(frozen=True)
class ModeRequest:
    """DO_SET_MODE parameters (param1 = custom-mode flag)."""

    custom_main: int
    custom_sub: int = 0


@dataclass(frozen=True)
class VelocitySetpoint:
    """One SET_POSITION_TARGET_LOCAL_NED in the vehicle's local frame: what it flies."""

    type_mask: int
    vel_ne_m_s: tuple[float, float]
    local_down_m: float  # position z (used unless the mask ignores it)
    vd_m_s: float  # velocity z (used unless the mask ignores it)


class Profile(Protocol):
    """What the station does differently for one autopilot firmware."""

    @property
    def kind(self) -> AutopilotKind:
        """The firmware, as the HEARTBEAT's autopilot field names it."""
        ...

    # --- modes ---------------------------------------------------------------------------
    def mode_name(self, custom_mode: int) -> str:
        """A HEARTBEAT custom_mode's name as QGroundControl shows it."""
        ...

    def offboard_mode(self) -> ModeRequest:
        """The mode in which the vehicle follows streamed setpoints."""
        ...

    def hold_mode(self) -> ModeRequest:
        """The mode that holds position where the vehicle is."""
        ...

    def is_offboard(self, custom_mode: int) -> bool:
        """Whether this custom_mode follows streamed setpoints."""
        ...

    def is_hold(self, custom_mode: int) -> bool:
        """Whether this custom_mode holds position."""
        ...

    # --- take-off ------------------------------------------------------------------------
    @property
    def takes_off_in_offboard(self) -> bool:
        """True: set the offboard mode before arming and take off in it (nothing to switch
        afterwards); False: take off in the mode it is in, and switch to the offboard mode
        once setpoints stream."""
        ...

    def takeoff_altitude_m(self, altitude_amsl_m: float, rel_alt_m: float) -> float:
        """MAV_CMD_NAV_TAKEOFF's param7 for this target altitude (AMSL or relative)."""
        ...

    # --- setpoints -----------------------------------------------------------------------
    def velocity_setpoint(self, vel_ne_m_s: tuple[float, float], local_down_target_m: float,
                          local_down_now_m: float | None) -> VelocitySetpoint:
        """Fly north/east at vel_ne_m_s holding local_down_target_m (local frame, m; the
        vehicle's current local down, or None before its first local position)."""
        ...

    # --- streams -------------------------------------------------------------------------
    @property
    def legacy_stream_fallback(self) -> bool:
        """Whether a vehicle that refuses or ignores MAV_CMD_SET_MESSAGE_INTERVAL is asked
        again with the legacy REQUEST_DATA_STREAM."""
        ...

    # --- other stations ------------------------------------------------------------------
    @property
    def offboard_means_streaming(self) -> bool:
        """Whether a vehicle in the offboard mode shows that someone streams it setpoints
        right now (the firmware leaves that mode soon after the stream ends)."""
        ...
