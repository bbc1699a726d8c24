"""The mission protocol (vehicle_sim/autopilot/mission.py), sans I/O: upload, download, clear,
set current, MISSION_CURRENT, the errors, retries and timeouts, in simulated time, driven
through the real message path (vehicle_sim.loopback) with pymavlink messages."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind
from vehicle_sim.channels import Channel
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

M = mavlink
MISSION, FENCE, RALLY = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE,
                         M.MAV_MISSION_TYPE_RALLY)
REL_INT = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
LAT, LON = 47.397742, 8.545594


def make(kind: AutopilotKind = AutopilotKind.PX4, channels: int = 1) -> LoopbackGcs:
    world = World(np.array([[0.0, 0.0]]), WorldConfig(personality=kind, channel_count=channels),
                  log=lambda _t: None)
    g = LoopbackGcs(world)
    g.run(0.1)
    return g


def wp(seq: int, north_m: float = 0.0, alt: float = 10.0, *, kind: int = MISSION,
       command: int = M.MAV_CMD_NAV_WAYPOINT, frame: int = REL_INT, p1: float = 0.0,
       current: int = 0) -> Any:
    lat = LAT + north_m / 111_200.0
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, command, current, 1, p1, 1.0,
                                              0.0, math.nan, round(lat * 1e7), round(LON * 1e7),
                                              alt, kind)


def since(g: LoopbackGcs, start: int, kind: str) -> list[Any]:
    return [r.msg for r in g.received[start:] if r.msg.get_type() == kind]


def upload(g: LoopbackGcs, items: list[Any], kind: int = MISSION,
           channel: Channel = Channel.GCS) -> Any:
    """Answer each request with the item it asks for; the vehicle's MISSION_ACK."""
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, len(items), kind), channel)
    for _ in range(len(items) + 1):
        acks = since(g, start, "MISSION_ACK")
        if acks:
            return acks[-1]
        req = since(g, start, "MISSION_REQUEST_INT")[-1]
        assert req.mission_type == kind
        g.send(1, items[req.seq], channel)
    return since(g, start, "MISSION_ACK")[-1]


def download(g: LoopbackGcs, kind: int = MISSION) -> list[Any]:
    start = len(g.received)
    g.send(1, M.MAVLink_mission_request_list_message(1, 1, kind))
    count = since(g, start, "MISSION_COUNT")[-1]
    assert count.mission_type == kind
    for seq in range(count.count):
        g.send(1, M.MAVLink_mission_request_int_message(1, 1, seq, kind))
    g.send(1, M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, kind))
    return since(g, start, "MISSION_ITEM_INT")


# --- upload and download --------------------------------------------------------------------
def test_upload_then_download_returns_the_same_items() -> None:
    g = make()
    items = [wp(0, 0.0, current=1), wp(1, 20.0, 12.0), wp(2, 40.0, 15.0)]
    ack = upload(g, items)
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, MISSION)
    assert (ack.target_system, ack.target_component) == (255, 190)
    back = download(g)
    assert [(i.seq, i.x, i.y, i.z, i.command, i.frame) for i in back] == [
        (i.seq, i.x, i.y, i.z, i.command, i.frame) for i in items]
    assert [i.current for i in back] == [1, 0, 0]  # item 0 is the current one
    assert math.isnan(back[0].param4) and back[0].param2 == 1.0


def test_fence_and_rally_lists_are_kept_apart_from_the_mission() -> None:
    g = make()
    circle = wp(0, 0.0, 0.0, kind=FENCE, command=M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                frame=M.MAV_FRAME_GLOBAL_INT, p1=50.0)
    poly = [wp(k + 1, 10.0 * k, 0.0, kind=FENCE, frame=M.MAV_FRAME_GLOBAL_INT, p1=3.0,
               command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION) for k in range(3)]
    assert upload(g, [circle, *poly], FENCE).type == M.MAV_MISSION_ACCEPTED
    rally = [wp(0, 5.0, 20.0, kind=RALLY, command=M.MAV_CMD_NAV_RALLY_POINT)]
    assert upload(g, rally, RALLY).type == M.MAV_MISSION_ACCEPTED
    assert upload(g, [wp(0)]).type == M.MAV_MISSION_ACCEPTED
    fence = download(g, FENCE)
    assert [f.command for f in fence] == [5003, 5002, 5002, 5002]
    assert fence[0].param1 == 50.0 and fence[1].param1 == 3.0
    assert [r.command for r in download(g, RALLY)] == [M.MAV_CMD_NAV_RALLY_POINT]
    assert len(download(g)) == 1


def test_count_zero_and_clear_all_empty_the_lists() -> None:
    g = make()
    upload(g, [wp(0), wp(1)])
    assert upload(g, []).type == M.MAV_MISSION_ACCEPTED
    assert download(g) == []
    upload(g, [wp(0)])
    upload(g, [wp(0, kind=RALLY, command=M.MAV_CMD_NAV_RALLY_POINT)], RALLY)
    start = len(g.received)
    g.send(1, M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_ALL))
    ack = since(g, start, "MISSION_ACK")[-1]
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_ALL)
    assert download(g) == [] and download(g, RALLY) == []


def test_the_last_item_again_after_the_ack_is_accepted_again() -> None:
    g = make()
    items = [wp(0), wp(1)]
    upload(g, items)
    start = len(g.received)
    g.send(1, items[1])  # our ACK was lost: the ground station sends the last item again
    assert since(g, start, "MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED


# --- errors ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("count", "kind", "result"), [
    (10001, MISSION, M.MAV_MISSION_NO_SPACE),
    (64, FENCE, M.MAV_MISSION_NO_SPACE),
    (32, RALLY, M.MAV_MISSION_NO_SPACE),
    (3, 7, M.MAV_MISSION_UNSUPPORTED),
])
def test_too_many_items_or_an_unknown_list_are_refused(count: int, kind: int,
                                                       result: int) -> None:
    g = make()
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, count, kind))
    assert since(g, start, "MISSION_ACK")[-1].type == result
    assert not since(g, start, "MISSION_REQUEST_INT")


@pytest.mark.parametrize(("item", "result"), [
    (wp(0, command=M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, p1=10.0), M.MAV_MISSION_ERROR),
    (wp(0, command=M.MAV_CMD_DO_SET_SERVO), M.MAV_MISSION_UNSUPPORTED),
    (wp(0, frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (wp(0, command=M.MAV_CMD_DO_CHANGE_SPEED), M.MAV_MISSION_UNSUPPORTED),  # needs FRAME_MISSION
])
def test_a_bad_item_ends_the_upload_with_its_error(item: Any, result: int) -> None:
    g = make()
    ack = upload(g, [item, wp(1)])
    assert ack.type == result
    assert download(g) == []  # nothing stored
    assert upload(g, [wp(0)]).type == M.MAV_MISSION_ACCEPTED  # and the next upload works


def test_an_item_of_another_list_is_refused_and_the_upload_goes_on() -> None:
    g = make()
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, 1, MISSION))
    g.send(1, wp(0, kind=FENCE))  # mission_type says fence, the count said mission
    assert [a.type for a in since(g, start, "MISSION_ACK")] == [M.MAV_MISSION_ERROR]
    g.send(1, wp(0))
    assert since(g, start, "MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED


def test_a_fence_polygon_needs_three_vertices_and_fence_items_only() -> None:
    g = make()
    two = wp(0, kind=FENCE, command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p1=2.0,
             frame=M.MAV_FRAME_GLOBAL_INT)
    assert upload(g, [two], FENCE).type == M.MAV_MISSION_ERROR
    assert upload(g, [wp(0, kind=FENCE)], FENCE).type == M.MAV_MISSION_ERROR


def test_px4_ignores_an_item_out_of_sequence_and_asks_again() -> None:
    g = make()
    items = [wp(0), wp(1), wp(2)]
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, 3, MISSION))
    g.send(1, items[0])
    g.send(1, items[2])  # skips seq 1
    assert not since(g, start, "MISSION_ACK")
    g.run(0.3)  # the retry: seq 1 again
    assert [r.seq for r in since(g, start, "MISSION_REQUEST_INT")] == [0, 1, 1]
    g.send(1, items[1])
    g.send(1, items[2])
    assert since(g, start, "MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED


def test_ardupilot_answers_an_item_out_of_sequence_and_goes_on() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    items = [wp(0), wp(1)]
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, 2, MISSION))
    g.send(1, items[1])
    assert since(g, start, "MISSION_ACK")[-1].type == M.MAV_MISSION_INVALID_SEQUENCE
    g.send(1, items[0])
    g.send(1, items[1])
    assert since(g, start, "MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED


def test_an_unanswered_upload_is_retried_every_250_ms_then_times_out_after_5_s() -> None:
    g = make()
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, 2, MISSION))
    g.run(6.0)
    requests = since(g, start, "MISSION_REQUEST_INT")
    assert 17 <= len(requests) <= 21 and {r.seq for r in requests} == {0}
    assert "Operation timeout" in g.statustexts(1)
    assert upload(g, [wp(0)]).type == M.MAV_MISSION_ACCEPTED  # idle again


def test_one_upload_at_a_time_per_vehicle_across_channels() -> None:
    g = make(channels=2)
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, 2, MISSION), Channel.GCS)
    g.send(1, M.MAVLink_mission_count_message(1, 1, 2, FENCE), Channel.API)
    api_acks = [r.msg for r in g.received[start:] if r.channel == Channel.API
                and r.msg.get_type() == "MISSION_ACK"]
    assert [a.type for a in api_acks] == [M.MAV_MISSION_ERROR]


def test_a_download_request_out_of_order_aborts_it() -> None:
    g = make()
    upload(g, [wp(0), wp(1), wp(2)])
    start = len(g.received)
    g.send(1, M.MAVLink_mission_request_list_message(1, 1, MISSION))
    g.send(1, M.MAVLink_mission_request_int_message(1, 1, 0, MISSION))
    g.send(1, M.MAVLink_mission_request_int_message(1, 1, 0, MISSION))  # again: answered
    g.send(1, M.MAVLink_mission_request_int_message(1, 1, 2, MISSION))  # skips 1: abort
    assert [i.seq for i in since(g, start, "MISSION_ITEM_INT")] == [0, 0]
    assert since(g, start, "MISSION_ACK")[-1].type == M.MAV_MISSION_ERROR


def test_messages_for_another_system_are_ignored() -> None:
    g = make()
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(0, 1, 2, MISSION))  # broadcast: not for PX4
    g.send(1, M.MAVLink_mission_request_list_message(2, 1, MISSION))
    assert not since(g, start, "MISSION_REQUEST_INT") and not since(g, start, "MISSION_COUNT")


# --- legacy float messages ------------------------------------------------------------------
def test_legacy_mission_request_gets_a_float_mission_item() -> None:
    g = make()
    upload(g, [wp(0, 30.0)])
    start = len(g.received)
    g.send(1, M.MAVLink_mission_request_list_message(1, 1, MISSION))
    g.send(1, M.MAVLink_mission_request_message(1, 1, 0, MISSION))
    item = since(g, start, "MISSION_ITEM")[-1]
    assert item.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert item.x == pytest.approx(LAT + 30.0 / 111_200.0, abs=1e-5)


def test_a_float_upload_is_answered_with_float_requests() -> None:
    g = make()
    start = len(g.received)
    g.send(1, M.MAVLink_mission_count_message(1, 1, 2, MISSION))
    g.send(1, M.MAVLink_mission_item_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0,
                                             1, 0, 0, 0, 0, LAT, LON, 10.0, MISSION))
    assert [r.seq for r in since(g, start, "MISSION_REQUEST")] == [1]
    # A ground station that only speaks _INT says so: the vehicle switches back.
    g.send(1, M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_UNSUPPORTED, MISSION))
    assert [r.seq for r in since(g, start, "MISSION_REQUEST_INT")] == [0, 1]
    g.send(1, wp(1))
    assert since(g, start, "MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED
    assert download(g)[0].x == pytest.approx(LAT * 1e7, abs=40)  # float32 degrees


# --- current item ---------------------------------------------------------------------------
def test_mission_current_streams_at_1_hz_with_total_and_state() -> None:
    g = make()
    g.run(1.0)
    empty = g.latest[(1, "MISSION_CURRENT")]
    assert (empty.total, empty.mission_state) == (0xFFFF, M.MISSION_STATE_UNKNOWN)
    upload(g, [wp(0), wp(1), wp(2)])
    start = len(g.received)
    g.run(3.0)
    cur = since(g, start, "MISSION_CURRENT")
    assert len(cur) == 3
    assert (cur[-1].seq, cur[-1].total, cur[-1].mission_state) == (
        0, 3, M.MISSION_STATE_NOT_STARTED)


def test_set_current_answers_with_mission_current_and_refuses_out_of_range() -> None:
    g = make()
    upload(g, [wp(0), wp(1), wp(2)])
    start = len(g.received)
    g.send(1, M.MAVLink_mission_set_current_message(1, 1, 2))
    assert since(g, start, "MISSION_CURRENT")[-1].seq == 2
    g.send(1, M.MAVLink_mission_set_current_message(1, 1, 3))
    assert "WPM: WP CURR CMD: Not in list" in g.statustexts(1)
    assert g.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == M.MAV_RESULT_ACCEPTED
    assert g.latest[(1, "MISSION_CURRENT")].seq == 1
    assert g.command(1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 5) == M.MAV_RESULT_DENIED
    assert [i.current for i in download(g)] == [0, 1, 0]


def test_autopilot_version_says_missions_fences_and_rally_points() -> None:
    g = make()
    g.command(1, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    caps = g.latest[(1, "AUTOPILOT_VERSION")].capabilities
    for bit in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY):
        assert caps & bit


def test_ardupilot_sends_home_as_item_0() -> None:
    g = make(AutopilotKind.ARDUPILOT)
    upload(g, [wp(0), wp(1, 20.0), wp(2, 40.0)])
    items = download(g)
    assert len(items) == 3 and items[0].frame == M.MAV_FRAME_GLOBAL_INT
    assert items[0].x == round(LAT * 1e7) and items[0].z == pytest.approx(488.0, abs=0.01)
    g.run(1.0)
    assert g.latest[(1, "MISSION_CURRENT")].total == 2  # home is not counted
