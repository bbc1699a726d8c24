"""The ArduCopter personality streams and boots as ArduCopter SITL, sans I/O
(vehicle_sim/autopilot/ardupilot_streams.py, readiness.py): HEARTBEAT only until asked, the
SRn_* stream groups (REQUEST_DATA_STREAM, PARAM_SET, SET_MESSAGE_INTERVAL), the EKF and GPS
ready USING_GPS_S after boot with AP_NavEKF3's texts and "PreArm: ..." refusals meanwhile."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode
from vehicle_sim.autopilot.ardupilot import USING_GPS_S, ArduCopter, ArduCopterPreset
from vehicle_sim.autopilot.registry import PERSONALITIES, personality_of
from vehicle_sim.channels import Channel
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
FAILED = mavlink.MAV_RESULT_FAILED
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
S = mavlink


def make(channels: int = 1) -> LoopbackGcs:
    cfg = WorldConfig(personality=ArduCopter(), channel_count=channels)
    return LoopbackGcs(World(np.array([[0.0, 0.0]]), cfg, log=lambda _t: None))


def kinds(g: LoopbackGcs, since: int = 0, channel: int | None = None) -> Counter[str]:
    return Counter(r.msg.get_type() for r in g.received[since:]
                   if channel is None or r.channel == channel)


def ask(g: LoopbackGcs, stream_id: int, rate_hz: int, start: int = 1,
        channel: Channel = Channel.GCS) -> None:
    g.send(1, mavlink.MAVLink_request_data_stream_message(1, 1, stream_id, rate_hz, start),
           channel)


def about(n: int, expected: int) -> bool:
    """A count of a stream over a window: phase-aligned streams may gain or lose one."""
    return abs(n - expected) <= 1


def param(g: LoopbackGcs, name: str) -> float:
    return float(g.autopilot(1).params.get(name))


def test_link_sim_offers_the_sitl_one_and_a_kind_means_the_preset_one() -> None:
    assert type(PERSONALITIES["ardupilot"]) is ArduCopter
    assert isinstance(personality_of(AutopilotKind.ARDUPILOT), ArduCopterPreset)


def test_nothing_but_heartbeat_until_a_ground_station_asks() -> None:
    g = make()
    g.run(20.0)
    seen = set(kinds(g)) - {"STATUSTEXT"}
    assert seen == {"HEARTBEAT", "NAMED_VALUE_INT"}  # (the project's LATCH report)
    assert all(param(g, f"SR0_{s}") == 0 for s in ("EXT_STAT", "POSITION", "EXTRA1"))


def test_request_data_stream_sets_a_group_and_its_srn_rate() -> None:
    g = make()
    ask(g, S.MAV_DATA_STREAM_POSITION, 5)
    assert param(g, "SR0_POSITION") == 5
    start = len(g.received)
    g.run(2.0)
    seen = kinds(g, start)
    assert about(seen["GLOBAL_POSITION_INT"], 10) and about(seen["LOCAL_POSITION_NED"], 10)
    assert "SYS_STATUS" not in seen and "ATTITUDE" not in seen
    ask(g, S.MAV_DATA_STREAM_EXTENDED_STATUS, 2)
    ask(g, S.MAV_DATA_STREAM_POSITION, 5, start=0)  # stop
    start = len(g.received)
    g.run(2.0)
    seen = kinds(g, start)
    assert all(about(seen[k], 4) for k in ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"))
    assert "GLOBAL_POSITION_INT" not in seen
    assert param(g, "SR0_POSITION") == 0


def test_all_streams_and_set_message_interval_for_what_no_group_has() -> None:
    g = make()
    ask(g, S.MAV_DATA_STREAM_ALL, 4)
    assert g.command(1, S.MAV_CMD_SET_MESSAGE_INTERVAL, S.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                     500_000) == ACCEPTED
    start = len(g.received)
    g.run(1.0)
    seen = kinds(g, start)
    for kind in ("SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                 "ATTITUDE", "VFR_HUD", "SYSTEM_TIME", "BATTERY_STATUS"):
        assert about(seen[kind], 4), kind
    assert about(seen["EXTENDED_SYS_STATE"], 2)
    assert "HOME_POSITION" not in seen  # in no group: REQUEST_MESSAGE it
    assert param(g, "SR0_PARAMS") == 0  # ALL leaves PARAMS alone, as ArduPilot


def test_srn_parameters_are_per_channel_and_apply_when_set() -> None:
    g = make(channels=2)
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"SR1_EXTRA1", 4.0,
                                                mavlink.MAV_PARAM_TYPE_INT16))
    start = len(g.received)
    g.run(1.0)
    assert about(kinds(g, start, channel=Channel.API)["ATTITUDE"], 4)
    assert kinds(g, start, channel=Channel.GCS)["ATTITUDE"] == 0
    ask(g, S.MAV_DATA_STREAM_EXTRA1, 2, channel=Channel.GCS)
    assert param(g, "SR0_EXTRA1") == 2 and param(g, "SR1_EXTRA1") == 4


def test_the_gps_and_ekf_are_ready_after_boot_with_arducopters_texts() -> None:
    g = make()
    ask(g, S.MAV_DATA_STREAM_EXTENDED_STATUS, 1)
    g.run(1.5)
    gps = g.latest[(1, "GPS_RAW_INT")]
    assert gps.fix_type == S.GPS_FIX_TYPE_NO_FIX and gps.satellites_visible == 0
    mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert g.command(1, S.MAV_CMD_DO_SET_MODE, mode, int(CopterMode.GUIDED)) == ACCEPTED
    assert g.command(1, S.MAV_CMD_COMPONENT_ARM_DISARM, 1) == FAILED
    assert g.statustexts(1)[-1] == "PreArm: AHRS: Waiting for 3D fix"
    g.run(5.0)
    gps = g.latest[(1, "GPS_RAW_INT")]
    assert gps.fix_type == S.GPS_FIX_TYPE_RTK_FIXED and gps.satellites_visible == 10
    assert not g.latest[(1, "SYS_STATUS")].onboard_control_sensors_health & PREARM
    assert g.command(1, S.MAV_CMD_COMPONENT_ARM_DISARM, 1) == FAILED
    assert g.statustexts(1)[-1] == "PreArm: Need Position Estimate"
    g.run(USING_GPS_S - 6.5 + 1.1)
    assert g.latest[(1, "SYS_STATUS")].onboard_control_sensors_health & PREARM
    assert g.command(1, S.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    texts = g.statustexts(1)
    for text in ("EKF3 IMU0 initialised", "AHRS: EKF3 active",
                 "EKF3 IMU0 tilt alignment complete",
                 "EKF3 IMU0 MAG0 initial yaw alignment complete", "EKF3 IMU0 origin set",
                 "Field Elevation Set: 488m", "EKF3 IMU0 is using GPS",
                 "EKF3 IMU1 is using GPS"):
        assert text in texts, text
    assert texts.index("EKF3 IMU0 initialised") < texts.index("EKF3 IMU0 is using GPS")


@pytest.mark.parametrize("personality", [ArduCopterPreset()])
def test_the_preset_one_streams_and_is_ready_at_once(personality: ArduCopter) -> None:
    cfg = WorldConfig(personality=personality, channel_count=1)
    g = LoopbackGcs(World(np.array([[0.0, 0.0]]), cfg, log=lambda _t: None))
    g.run(1.1)
    assert {"SYS_STATUS", "GPS_RAW_INT", "LOCAL_POSITION_NED", "MISSION_CURRENT"} <= set(
        kinds(g))
    assert g.command(1, S.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
