"""The station's ArduCopter profile against docs/mavlink-facts.md ("ArduCopter"): its mode
numbers, GUIDED and LOITER, the 3527 setpoint with a climb rate from the altitude error."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.station.profiles import ModeRequest, VelocitySetpoint, profile_for
from gcs.station.profiles.ardupilot import (
    ALT_GAIN_1_S,
    MASK_VEL_ONLY,
    MAX_VD_M_S,
    ArduCopterProfile,
)
from linkwire.modes import AutopilotKind

COPTER = ArduCopterProfile()


def test_it_is_the_registered_profile_of_ardupilot() -> None:
    assert isinstance(profile_for(AutopilotKind.ARDUPILOT), ArduCopterProfile)
    assert COPTER.kind is AutopilotKind.ARDUPILOT


def test_velocity_only_is_mask_3527() -> None:
    assert MASK_VEL_ONLY == 3527  # 0x0DC7
    assert MASK_VEL_ONLY == (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
                             | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                             | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
                             | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                             | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
                             | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                             | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                             | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


@pytest.mark.parametrize(("down_now_m", "vd_m_s"), [
    (-9.5, -0.5 * ALT_GAIN_1_S),  # 0.5 m low: climb (down is negative)
    (-10.25, 0.25 * ALT_GAIN_1_S),  # 0.25 m high: descend
    (0.0, -MAX_VD_M_S),  # far below: climb at the limit
    (-30.0, MAX_VD_M_S),  # far above: descend at the limit
    (None, 0.0),  # no local position yet: no climb rate
])
def test_a_velocity_setpoint_is_3d_velocity_with_vz_from_the_altitude_error(
        down_now_m: float | None, vd_m_s: float) -> None:
    sp = COPTER.velocity_setpoint((1.0, 2.0), -10.0, down_now_m)
    assert sp == VelocitySetpoint(3527, (1.0, 2.0), 0.0, pytest.approx(vd_m_s))


@pytest.mark.parametrize(("number", "name"), [
    (0, "STABILIZE"), (2, "ALT_HOLD"), (3, "AUTO"), (4, "GUIDED"), (5, "LOITER"), (6, "RTL"),
    (9, "LAND"), (17, "BRAKE"),
])
def test_modes_are_plain_numbers_named_as_qgroundcontrol_shows(number: int, name: str) -> None:
    assert COPTER.mode_name(number) == name


def test_an_unknown_mode_says_its_number() -> None:
    assert COPTER.mode_name(99) == "MODE.99"


def test_offboard_is_guided_and_hold_is_loiter() -> None:
    assert COPTER.offboard_mode() == ModeRequest(4)
    assert COPTER.hold_mode() == ModeRequest(5)
    assert COPTER.is_offboard(4) and not COPTER.is_offboard(5)
    assert COPTER.is_hold(5) and COPTER.is_hold(17)  # LOITER, or BRAKE
    assert not COPTER.is_hold(4) and not COPTER.is_hold(16)  # GUIDED, POSHOLD


def test_guided_arm_then_take_off_to_a_relative_altitude() -> None:
    assert COPTER.takes_off_in_offboard
    assert COPTER.takeoff_altitude_m(altitude_amsl_m=498.0, rel_alt_m=10.0) == 10.0


def test_streams_and_what_guided_says_about_another_station() -> None:
    assert COPTER.legacy_stream_fallback  # REQUEST_DATA_STREAM when the interval is refused
    # GUIDED outlives a setpoint stream (it only stops after GUID_TIMEOUT): it proves nothing
    assert not COPTER.offboard_means_streaming
