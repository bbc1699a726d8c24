"""The station's profile of PX4 (docs/mavlink-facts.md, "PX4 SITL conventions").

custom_mode = main << 16 | sub << 24, Hold is AUTO.LOITER (QGroundControl's "HOLD"). It takes
"velocity xy + position z" (mask 3555), so the altitude is held by position. Take-off first
(NAV_TAKEOFF's altitude is AMSL), then OFFBOARD once setpoints stream at more than 2 Hz;
PX4 leaves OFFBOARD within COM_OF_LOSS_T of the last setpoint, so a vehicle in OFFBOARD is
being streamed setpoints. It streams on request with MAV_CMD_SET_MESSAGE_INTERVAL.
"""

from __future__ import annotations

from gcs.station.profiles.base import (
    ACCEL_AND_YAW,
    ModeRequest,
    VelocitySetpoint,
    ignore_mask,
)
from linkwire.modes import AutopilotKind, PX4Mode, px4_main_sub

#: Velocity north/east, position down (hold the altitude), no yaw: 3555.
MASK_VEL_XY_POS_Z = ignore_mask("x", "y", "vz", *ACCEL_AND_YAW)


class PX4Profile:
    """PX4: OFFBOARD after take-off, altitude held by position z."""

    kind = AutopilotKind.PX4
    takes_off_in_offboard = False
    legacy_stream_fallback = False
    offboard_means_streaming = True

    def mode_name(self, custom_mode: int) -> str:
        mode = PX4Mode.from_custom_mode(custom_mode)
        if mode is not None:
            return mode.name
        main, sub = px4_main_sub(custom_mode)
        return f"AUTO.{sub}" if main == PX4Mode.HOLD.main else f"MODE.{main}"

    def offboard_mode(self) -> ModeRequest:
        return ModeRequest(PX4Mode.OFFBOARD.main)

    def hold_mode(self) -> ModeRequest:
        return ModeRequest(PX4Mode.HOLD.main, PX4Mode.HOLD.sub)

    def is_offboard(self, custom_mode: int) -> bool:
        return px4_main_sub(custom_mode)[0] == PX4Mode.OFFBOARD.main

    def is_hold(self, custom_mode: int) -> bool:
        return px4_main_sub(custom_mode) == PX4Mode.HOLD.value

    def takeoff_altitude_m(self, altitude_amsl_m: float, rel_alt_m: float) -> float:
        return altitude_amsl_m

    def velocity_setpoint(self, vel_ne_m_s: tuple[float, float], local_down_target_m: float,
                          local_down_now_m: float | None) -> VelocitySetpoint:
        return VelocitySetpoint(MASK_VEL_XY_POS_Z, vel_ne_m_s, local_down_target_m, 0.0)
