"""The station's PX4 profile against docs/mavlink-facts.md ("PX4 SITL conventions"): its
custom_mode encoding and mode names, the OFFBOARD and Hold requests, the 3555 setpoint."""

from __future__ import annotations

import pytest
from pymavlink import mavutil

from gcs.station.profiles import ModeRequest, VelocitySetpoint, profile_for
from gcs.station.profiles.px4 import MASK_VEL_XY_POS_Z, PX4Profile
from linkwire.modes import AutopilotKind, PX4Mode

PX4 = PX4Profile()


def custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT custom_mode as the facts page gives it: main << 16 | sub << 24."""
    return main << 16 | sub << 24


def test_it_is_the_registered_profile_of_px4() -> None:
    assert isinstance(profile_for(AutopilotKind.PX4), PX4Profile)
    assert PX4.kind is AutopilotKind.PX4


def test_velocity_xy_with_position_z_is_mask_3555() -> None:
    assert MASK_VEL_XY_POS_Z == 3555  # 0x0DE3


def test_a_velocity_setpoint_holds_the_altitude_by_position() -> None:
    sp = PX4.velocity_setpoint((2.0, -1.0), -10.0, -7.0)
    assert sp == VelocitySetpoint(3555, (2.0, -1.0), -10.0, 0.0)
    # the current altitude plays no part: PX4's own loop holds z
    assert PX4.velocity_setpoint((2.0, -1.0), -10.0, None) == sp


@pytest.mark.parametrize(("main", "sub", "name"), [
    (1, 0, "MANUAL"), (2, 0, "ALTCTL"), (3, 0, "POSCTL"), (5, 0, "ACRO"), (6, 0, "OFFBOARD"),
    (7, 0, "STABILIZED"), (4, 1, "READY"), (4, 2, "TAKEOFF"), (4, 3, "HOLD"),
    (4, 4, "MISSION"), (4, 5, "RTL"), (4, 6, "LAND"),
])
def test_mode_names_are_those_qgroundcontrol_shows(main: int, sub: int, name: str) -> None:
    assert PX4.mode_name(custom_mode(main, sub)) == name


def test_auto_loiter_is_hold_and_unknown_modes_say_their_numbers() -> None:
    assert custom_mode(4, 3) == PX4Mode.HOLD.custom_mode == 0x03040000
    assert PX4.mode_name(custom_mode(4)) == "HOLD"  # AUTO without a sub mode is Hold
    assert PX4.mode_name(custom_mode(4, 9)) == "AUTO.9"
    assert PX4.mode_name(custom_mode(8)) == "MODE.8"  # RATTITUDE: not a mode the station knows


def test_offboard_and_hold_requests_are_what_mavsdk_sends() -> None:
    # MAVSDK's offboard start sends DO_SET_MODE (.., 6, 0), its stop (.., 4, 3)
    assert PX4.offboard_mode() == ModeRequest(6, 0)
    assert PX4.offboard_mode().custom_main == mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
    assert PX4.hold_mode() == ModeRequest(4, 3)


def test_offboard_is_main_mode_6_and_hold_is_auto_loiter() -> None:
    assert PX4.is_offboard(custom_mode(6))
    assert not PX4.is_offboard(custom_mode(4, 3))
    assert PX4.is_hold(custom_mode(4, 3))
    assert not PX4.is_hold(custom_mode(4, 4)) and not PX4.is_hold(custom_mode(6))
    assert not PX4.is_hold(custom_mode(3))  # POSCTL holds too, but it is not Hold


def test_take_off_then_offboard_with_an_amsl_altitude() -> None:
    assert not PX4.takes_off_in_offboard
    assert PX4.takeoff_altitude_m(altitude_amsl_m=498.0, rel_alt_m=10.0) == 498.0


def test_streams_and_what_offboard_says_about_another_station() -> None:
    assert not PX4.legacy_stream_fallback  # SET_MESSAGE_INTERVAL only
    # PX4 leaves OFFBOARD within COM_OF_LOSS_T of the last setpoint: in it, someone streams
    assert PX4.offboard_means_streaming
