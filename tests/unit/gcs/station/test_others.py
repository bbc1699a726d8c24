"""Other ground stations, sans-I/O (gcs.station.others): who is only heard, who commands the
vehicles, which ACKs are ours, and what a failsafe says when another station is about."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.transport import VehicleKey
from gcs.station.others import ACK_WINDOW_S, MAX_STATIONS, Evidence, OtherStations

V1, V2 = VehicleKey(0, 1), VehicleKey(0, 2)
QGC = ("127.0.0.1", 14551)


def frame(msg: object, sysid: int, compid: int) -> object:
    """A message as decoded from the wire: its header's sysid and compid set."""
    mav = mavlink.MAVLink(None, sysid, compid)
    return mav.parse_char(msg.pack(mav))  # type: ignore[attr-defined]


def gcs_heartbeat(sysid: int = 255, compid: int = 190) -> object:
    return frame(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS,
                                                   mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
                 sysid, compid)


def set_mode_to(target: int, sysid: int = 254) -> object:
    return frame(mavlink.MAVLink_command_long_message(target, 1, mavlink.MAV_CMD_DO_SET_MODE,
                                                      0, 1, 3, 0, 0, 0, 0, 0), sysid, 190)


def ack(command: int, target_system: int, target_component: int) -> object:
    return frame(mavlink.MAVLink_command_ack_message(command, 0, 0, 0, target_system,
                                                     target_component), 1, 1)


def names(key: VehicleKey) -> str:
    return f"vehicle sysid {key.sysid}"


def test_a_station_only_heard_is_news_once_and_not_commanding() -> None:
    others = OtherStations(255, 190)
    others.gcs_message(0, QGC, V1, gcs_heartbeat(), 1.0)
    others.gcs_message(0, QGC, V1, gcs_heartbeat(), 2.0)
    [qgc] = others.take_news()
    assert others.take_news() == []
    assert not qgc.commanding and qgc.evidence == {Evidence.HEARTBEAT}
    assert qgc.describe(names) == ("ground station sysid 255 compid 190 (heard through "
                                   "vehicle sysid 1)")
    assert others.commanding() == []


def test_a_station_that_commands_is_news_again_and_named_with_the_command() -> None:
    others = OtherStations(255, 190)
    others.gcs_message(0, QGC, None, gcs_heartbeat(254), 1.0)
    assert len(others.take_news()) == 1
    others.gcs_message(0, QGC, None, set_mode_to(2), 2.0)
    [other] = others.take_news()
    assert other.commanding and other.commanded == {V2}
    assert others.commanding({V2}) == [other] and others.commanding({V1}) == []
    assert other.describe(names) == ("ground station sysid 254 compid 190 at 127.0.0.1:14551 "
                                     "(commanding vehicle sysid 2: DO_SET_MODE)")


def test_our_acks_are_ours_and_an_unasked_one_is_another_station_with_our_ids() -> None:
    others = OtherStations(255, 190)
    others.sent_command(V1, mavlink.MAV_CMD_DO_SET_MODE, 10.0)
    assert others.vehicle_ack(V1, ack(mavlink.MAV_CMD_DO_SET_MODE, 255, 190), 11.0)
    assert others.stations == {}
    # the same ACK long after we sent it, or of a command we never sent: not ours
    late = 10.0 + ACK_WINDOW_S + 1.0
    others.vehicle_ack(V1, ack(mavlink.MAV_CMD_DO_SET_MODE, 255, 190), late)
    others.vehicle_ack(V2, ack(mavlink.MAV_CMD_NAV_LAND, 255, 190), 12.0)
    [twin] = others.stations.values()
    assert (twin.sysid, twin.compid) == (255, 190) and Evidence.UNASKED_ACK in twin.evidence
    assert twin.commanded == {V1, V2}


def test_an_ack_to_another_station_names_it_and_a_data_request_is_presence_only() -> None:
    others = OtherStations(255, 190)
    assert not others.vehicle_ack(V1, ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 250, 1), 1.0)
    [asking] = others.stations.values()
    assert not asking.commanding and asking.evidence == {Evidence.REQUEST}
    assert not others.vehicle_ack(V1, ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 250, 1), 2.0)
    assert asking.commanding and asking.last_command == "COMPONENT_ARM_DISARM"


def test_with_forwarded_commands_every_ack_to_us_is_ours() -> None:
    others = OtherStations(255, 190, unasked_acks=False)
    assert others.vehicle_ack(V1, ack(mavlink.MAV_CMD_NAV_LAND, 255, 190), 1.0)
    assert others.stations == {}


def test_a_failsafe_near_another_station_names_it_and_the_second_is_not_fought_over() -> None:
    others = OtherStations(255, 190)
    note, give_up = others.failsafe_note(V1, 5.0, 1, names)
    assert (note, give_up) == ("", False)  # nobody else about: an ordinary failsafe
    others.gcs_message(0, QGC, V1, gcs_heartbeat(254), 4.0)
    note, give_up = others.failsafe_note(V1, 5.0, 1, names)
    assert "another ground station sysid 254 compid 190" in note and not give_up
    note, give_up = others.failsafe_note(V1, 6.0, 2, names)
    assert give_up and "not fighting over it" in note
    assert others.failsafe_note(V1, 100.0, 2, names) == ("", False)  # heard too long ago


def test_hostile_input_cannot_grow_the_table() -> None:
    others = OtherStations(255, 190)
    for sysid in range(MAX_STATIONS + 10):
        others.gcs_message(0, QGC, None, gcs_heartbeat(sysid % 250 + 1, sysid // 250 + 100),
                           1.0)
    assert len(others.stations) == MAX_STATIONS and others.dropped == 10


def test_a_station_first_heard_from_a_vehicle_address_is_heard_through_that_vehicle() -> None:
    """Its forwarded heartbeat came before the vehicle's own: the address is the vehicle's."""
    others = OtherStations(255, 190)
    vehicle_address = ("127.0.0.1", 40897)
    others.gcs_message(0, vehicle_address, None, gcs_heartbeat(), 1.0)
    others.reattribute({V1: vehicle_address, V2: ("127.0.0.1", 40898)})
    [other] = others.stations.values()
    assert other.addresses == [] and other.via == {V1}
