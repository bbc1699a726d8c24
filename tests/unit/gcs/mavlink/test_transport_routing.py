"""The transport's routing rules, sans-I/O (datagrams handed to `receive_datagram`, no socket):
one sysid one vehicle, strangers get nothing, MAVLink 1 and unsigned frames counted, the
peer table bounded; and the station clock's refusal of foreign or jumping stamps."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v10 import ardupilotmega as mavlink1
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink import transport
from gcs.mavlink.transport import MavlinkTransport, VehicleKey
from gcs.mavlink.urls import parse_url
from gcs.station.station import MAX_JUMP_S, StationClock

A, B = ("127.0.0.1", 5001), ("127.0.0.1", 5002)


def heartbeat(mav: Any) -> bytes:
    return bytes(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3).pack(mav))


def links() -> tuple[MavlinkTransport, list[tuple[Any, str]], list[Any]]:
    got: list[tuple[Any, str]] = []
    conflicts: list[Any] = []
    lk = MavlinkTransport([parse_url("udpin://127.0.0.1:0")],
                      lambda key, msg: got.append((key, msg.get_type())))
    lk.on_conflict = lambda key, kept, other: conflicts.append((key, kept, other))
    return lk, got, conflicts


def test_the_first_source_of_a_sysid_keeps_it_and_a_second_is_dropped_and_reported() -> None:
    lk, got, conflicts = links()
    real, spoof = mavlink.MAVLink(None, 3, 1), mavlink.MAVLink(None, 3, 1)
    lk.receive_datagram(0, heartbeat(real), A)
    lk.receive_datagram(0, heartbeat(spoof), B)
    lk.receive_datagram(0, heartbeat(spoof), B)
    assert got == [((0, 3), "HEARTBEAT")]
    assert lk.routes[(0, 3)] == A
    assert conflicts == [((0, 3), A, B)]  # once per address
    assert lk.stats.dropped_by_reason["duplicate_sysid"] == 2


def test_a_silent_route_is_taken_over_by_a_new_address_and_said(
        monkeypatch: pytest.MonkeyPatch) -> None:
    lk, _, _ = links()
    changes: list[Any] = []
    lk.on_route_change = lambda key, old, new: changes.append((old, new))
    clock = [100.0]
    monkeypatch.setattr(transport, "wall_s", lambda: clock[0])
    lk.receive_datagram(0, heartbeat(mavlink.MAVLink(None, 3, 1)), A)
    clock[0] += lk.takeover_after_wall_s + 0.1
    lk.receive_datagram(0, heartbeat(mavlink.MAVLink(None, 3, 1)), B)
    assert lk.routes[(0, 3)] == B and changes == [(A, B)]


def test_telemetry_before_a_heartbeat_and_mavlink1_are_dropped_and_counted() -> None:
    lk, got, _ = links()
    v2 = mavlink.MAVLink(None, 200, 1)
    lk.receive_datagram(0, bytes(mavlink.MAVLink_attitude_message(
        4_000_000_000, 0, 0, 0, 0, 0, 0).pack(v2)), A)
    v1 = mavlink1.MAVLink(None, 7, 1)
    lk.receive_datagram(0, bytes(mavlink1.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(v1)), B)
    assert got == []
    drops = lk.stats.dropped_by_reason
    assert drops == {"no_heartbeat_yet": 1, "mavlink1": 1}
    assert lk.routes == {}


def test_unsigned_and_wrongly_signed_frames_are_told_apart() -> None:
    lk = MavlinkTransport([parse_url("udpin://127.0.0.1:0")], lambda key, msg: None,
                      signing_key=b"k" * 32)
    lk.receive_datagram(0, heartbeat(mavlink.MAVLink(None, 3, 1)), A)
    forger = mavlink.MAVLink(None, 3, 1)
    forger.signing.secret_key = b"j" * 32
    forger.signing.sign_outgoing = True
    forger.signing.timestamp = 1
    lk.receive_datagram(0, heartbeat(forger), A)
    assert lk.stats.dropped_by_reason == {"unsigned": 1, "signature": 1}


def test_the_peer_table_is_bounded_and_strangers_get_no_heartbeat(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(transport, "MAX_PEERS", 50)
    lk, _, _ = links()
    lk.receive_datagram(0, heartbeat(mavlink.MAVLink(None, 1, 1)), A)
    for port in range(6000, 6200):
        lk.receive_datagram(0, b"\x00garbage", ("127.0.0.1", port))
    assert lk.peer_count <= 50 and lk.peers_forgotten >= 150
    assert lk.stats.dropped_by_reason["bad_data"] + lk.stats.dropped_by_reason.get(
        "unparseable", 0) + lk.stats.dropped_by_reason.get("truncated", 0) >= 200
    sent: list[Any] = []
    monkeypatch.setattr(lk, "_send_to", lambda net, addr, msg: sent.append(addr))
    monkeypatch.setattr(lk, "_transports", [object()])
    lk.broadcast(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert sent == [A]  # the vehicle's address only


def test_the_clock_refuses_a_jump_and_follows_each_vehicle_by_its_own_offset(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from gcs.station import station as station_module  # noqa: PLC0415

    wall = [10.0]
    monkeypatch.setattr(station_module, "wall_s", lambda: wall[0])
    clock = StationClock(10.0)
    clock.observe("a", 50_000)  # vehicle a booted 50 s ago, b 2 s ago: offsets differ
    clock.observe("b", 2_000)
    wall[0] += 0.1
    clock.observe("a", 51_000)
    clock.observe("b", 3_000)
    t = clock.now_s()
    assert t == pytest.approx(1.0, abs=1e-6)
    clock.observe("a", 4_000_000_000)  # one absurd stamp
    assert clock.now_s() == pytest.approx(t, abs=1e-6) and clock.jumps == 1
    wall[0] += 10.0  # nobody speaks for 10 s of wall time: the clock stops 0.5 s ahead
    assert clock.now_s() - t <= 0.5 + 1e-9
    assert MAX_JUMP_S > 0.5


def test_a_vehicle_key_names_network_and_sysid_and_its_mission_id_round_trips() -> None:
    key = VehicleKey(network=1, sysid=2)
    assert key == (1, 2) and key.vehicle_id == 1002
    assert VehicleKey(0, 7).vehicle_id == 7  # the first network's ids are its sysids
    assert VehicleKey.of_vehicle_id(1002) == key
    assert all(VehicleKey.of_vehicle_id(VehicleKey(n, s).vehicle_id) == (n, s)
               for n in range(3) for s in (1, 254))


def test_routes_are_keyed_by_vehicle_key() -> None:
    lk, got, _ = links()
    lk.receive_datagram(0, heartbeat(mavlink.MAVLink(None, 3, 1)), A)
    (key,) = lk.routes
    assert isinstance(key, VehicleKey) and (key.network, key.sysid) == (0, 3)
    assert got == [(key, "HEARTBEAT")]
