"""The wire contract both programs import (linkwire/), checked against pymavlink's own tables."""

from __future__ import annotations

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.latch import LATCH_REPORT_NAME, MAV_CMD_LATCH, LatchAction
from linkwire.modes import AutopilotKind, CopterMode, PX4Mode, px4_main_sub
from linkwire.signing import SIGNING_EPOCH_UNIX_S, load_signing_key, signing_timestamp

#: Our PX4 names that pymavlink spells otherwise (READY is not in its table).
PX4_NAME_IN_PYMAVLINK = {"HOLD": "LOITER"}


@pytest.mark.parametrize("mode", [m for m in PX4Mode if m not in (PX4Mode.READY, PX4Mode.ORBIT)],
                         ids=lambda m: m.name)
def test_px4_modes_match_pymavlink(mode: PX4Mode) -> None:
    _flags, main, sub = mavutil.px4_map[PX4_NAME_IN_PYMAVLINK.get(mode.name, mode.name)]
    assert (mode.main, mode.sub) == (main, sub)
    assert px4_main_sub(mode.custom_mode) == (main, sub)
    assert PX4Mode.from_custom_mode(mode.custom_mode) is mode


def test_px4_ready_and_auto_without_sub_mode() -> None:
    assert PX4Mode.READY.value == (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO,
                                   mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY)
    assert PX4Mode.from_main_sub(mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, 0) is PX4Mode.HOLD
    assert PX4Mode.from_main_sub(99, 0) is None
    # outside AUTO an unknown sub mode is the main mode; POSCTL's sub mode 1 is Orbit
    assert PX4Mode.from_main_sub(PX4Mode.OFFBOARD.main, 3) is PX4Mode.OFFBOARD
    assert PX4Mode.from_main_sub(mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, 1) is PX4Mode.ORBIT
    assert PX4Mode.from_main_sub(mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, 7) is PX4Mode.POSCTL
    assert PX4Mode.from_main_sub(mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, 99) is None
    assert PX4Mode.ORBIT.custom_mode == (3 << 16) | (1 << 24)


@pytest.mark.parametrize("mode", list(CopterMode), ids=lambda m: m.name)
def test_copter_modes_match_pymavlink(mode: CopterMode) -> None:
    assert mavutil.mode_mapping_acm[int(mode)] == mode.name
    assert CopterMode.from_number(int(mode)) is mode


def test_unknown_copter_mode_is_none() -> None:
    assert CopterMode.from_number(12345) is None


def test_autopilot_kind_round_trips_heartbeat_autopilot() -> None:
    assert AutopilotKind.from_heartbeat(mavlink.MAV_AUTOPILOT_PX4) is AutopilotKind.PX4
    assert (AutopilotKind.from_heartbeat(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
            is AutopilotKind.ARDUPILOT)
    assert AutopilotKind.from_heartbeat(mavlink.MAV_AUTOPILOT_GENERIC) is None
    assert AutopilotKind("ardupilot").label == "ArduCopter"


def test_latch_command_is_user_1_and_actions_are_the_documented_numbers() -> None:
    assert MAV_CMD_LATCH == 31010
    assert [(a.name, int(a)) for a in LatchAction] == [("RELEASE", 0), ("ARM", 1),
                                                       ("APPROACH", 2)]
    assert len(LATCH_REPORT_NAME.encode()) <= 10  # NAMED_VALUE_INT.name is char[10]


def test_signing_timestamp_counts_10_us_since_2015() -> None:
    assert SIGNING_EPOCH_UNIX_S == 1420070400  # 2015-01-01T00:00:00Z
    assert signing_timestamp(SIGNING_EPOCH_UNIX_S + 1.5) == 150_000
    assert signing_timestamp(0.0) == 0  # a clock before 2015 never goes negative
    assert signing_timestamp() > 0


def test_signing_key_file_forms() -> None:
    key = bytes(range(32))
    assert load_signing_key(key.hex().encode() + b"\n") == key
    assert load_signing_key(key) == key
    assert len(load_signing_key(b"my passphrase")) == 32
    assert load_signing_key(b"a") != load_signing_key(b"b")
    with pytest.raises(ValueError, match="empty"):
        load_signing_key(b"  \n")
    with pytest.raises(ValueError, match="15 bytes of binary"):  # a truncated key
        load_signing_key(bytes(range(200, 215)))
    assert len(load_signing_key("clé du vol\n".encode())) == 32  # text is a passphrase
