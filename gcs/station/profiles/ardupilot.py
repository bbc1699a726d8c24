"""The station's profile of ArduCopter (docs/mavlink-facts.md, "ArduCopter").

Modes are plain custom_mode numbers; GUIDED follows setpoints, LOITER (or BRAKE) holds. The
flow is GUIDED, arm, then NAV_TAKEOFF with a relative altitude. Its setpoints are
all-or-nothing per group, so "velocity xy + position z" would be ignored: it gets full 3-D
velocity (mask 3527) with a climb rate from its altitude error (ALT_GAIN_1_S, at most
MAX_VD_M_S). It may stream nothing until asked, and an older one honours only the legacy
REQUEST_DATA_STREAM. GUIDED outlives the end of a setpoint stream (it only stops after
GUID_TIMEOUT), so GUIDED alone says nothing about another station.
"""

from __future__ import annotations

import numpy as np

from gcs.station.profiles.base import (
    ACCEL_AND_YAW,
    ModeRequest,
    VelocitySetpoint,
    ignore_mask,
)
from linkwire.modes import AutopilotKind, CopterMode

#: Velocity only, no yaw: 3527.
MASK_VEL_ONLY = ignore_mask("x", "y", "z", *ACCEL_AND_YAW)
#: The climb-rate loop on the altitude error (1/s), and its limit (m/s).
ALT_GAIN_1_S = 1.0
MAX_VD_M_S = 1.5


class ArduCopterProfile:
    """ArduCopter: GUIDED before arming, climb rate from the altitude error."""

    kind = AutopilotKind.ARDUPILOT
    takes_off_in_offboard = True
    legacy_stream_fallback = True
    offboard_means_streaming = False

    def mode_name(self, custom_mode: int) -> str:
        copter = CopterMode.from_number(custom_mode)
        return copter.name if copter is not None else f"MODE.{custom_mode}"

    def offboard_mode(self) -> ModeRequest:
        return ModeRequest(CopterMode.GUIDED)

    def hold_mode(self) -> ModeRequest:
        return ModeRequest(CopterMode.LOITER)

    def is_offboard(self, custom_mode: int) -> bool:
        return custom_mode == CopterMode.GUIDED

    def is_hold(self, custom_mode: int) -> bool:
        return custom_mode in (CopterMode.LOITER, CopterMode.BRAKE)

    def takeoff_altitude_m(self, altitude_amsl_m: float, rel_alt_m: float) -> float:
        return rel_alt_m

    def velocity_setpoint(self, vel_ne_m_s: tuple[float, float], local_down_target_m: float,
                          local_down_now_m: float | None) -> VelocitySetpoint:
        vd = 0.0
        if local_down_now_m is not None:
            vd = float(np.clip(ALT_GAIN_1_S * (local_down_target_m - local_down_now_m),
                               -MAX_VD_M_S, MAX_VD_M_S))
        return VelocitySetpoint(MASK_VEL_ONLY, vel_ne_m_s, 0.0, vd)
