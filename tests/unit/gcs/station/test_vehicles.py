"""The vehicle table joins a long STATUSTEXT's chunks (MAVLink 2's id and chunk_seq) into one
line, as PX4 and link-sim send texts longer than 50 characters, and stays bounded when a last
chunk never comes."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.transport import VehicleKey
from gcs.station.vehicles import (
    MAX_PENDING_STATUSTEXTS,
    AccuracySource,
    PositionAccuracy,
    VehicleTable,
)

KEY = VehicleKey(0, 1)


def received(msg: Any) -> Any:
    """The message as the transport hands it on: packed and parsed back by pymavlink."""
    sender = mavlink.MAVLink(None, 1, 1)
    return mavlink.MAVLink(None).parse_char(msg.pack(sender))


def table() -> tuple[VehicleTable, list[str]]:
    seen: list[str] = []
    t = VehicleTable(lambda: 0.0)
    t.on_statustext = lambda _track, text: seen.append(text)
    t.handle(KEY, received(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)))
    return t, seen


def chunks(text: str, text_id: int) -> list[Any]:
    parts = [text[k:k + 50] for k in range(0, len(text), 50)]
    return [received(mavlink.MAVLink_statustext_message(4, part.encode(), text_id, seq))
            for seq, part in enumerate(parts)]


def test_chunks_are_joined_into_one_line_in_order() -> None:
    t, seen = table()
    text = ("Failsafe activated: Connection to ground station lost, switching to Return "
            "mode after COM_DL_LOSS_T = 10 s")
    assert len(text) > 100  # three chunks
    for msg in chunks(text, 7):
        t.handle(KEY, msg)
    assert seen == [text]
    assert t.vehicles[KEY].last_statustext == text
    assert t.vehicles[KEY].statustext_chunks == {}


def test_a_short_text_without_an_id_is_one_line() -> None:
    t, seen = table()
    t.handle(KEY, received(mavlink.MAVLink_statustext_message(6, b"Takeoff detected", 0, 0)))
    assert seen == ["Takeoff detected"]


def test_texts_whose_last_chunk_never_comes_do_not_pile_up() -> None:
    t, seen = table()
    for text_id in range(1, 20):
        t.handle(KEY, chunks("x" * 120, text_id)[0])  # only the first, full chunk
    assert seen == []
    assert len(t.vehicles[KEY].statustext_chunks) <= MAX_PENDING_STATUSTEXTS + 1


# --- the horizontal accuracy of GPS_RAW_INT --------------------------------------------------
def gps_raw(fix: int = mavlink.GPS_FIX_TYPE_3D_FIX, eph: int = 70, h_acc: int = 0,
            v_acc: int = 0, vel_acc: int = 0) -> Any:
    return received(mavlink.MAVLink_gps_raw_int_message(
        1_000_000, fix, 473977418, 85455939, 488000, eph, 100, 0, 0, 12, 488000, h_acc, v_acc,
        vel_acc, 0, 0))


def accuracy_of(msg: Any, now_s: float = 0.0) -> PositionAccuracy:
    t, _ = table()
    t.now_s = lambda: now_s
    t.handle(KEY, msg)
    accuracy = t.vehicles[KEY].accuracy
    assert accuracy is not None
    return accuracy


def test_h_acc_is_the_accuracy_in_millimetres() -> None:
    acc = accuracy_of(gps_raw(h_acc=590, v_acc=900, vel_acc=70), now_s=12.5)
    assert acc.sigma_m == 0.59
    assert acc.source is AccuracySource.H_ACC
    assert acc.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX
    assert acc.age_s(13.0) == 0.5
    assert acc.as_dict() == {"sigma_m": 0.59, "source": "GPS_RAW_INT h_acc", "fix_type": 3}


def test_an_rtk_fix_and_its_h_acc_are_kept() -> None:
    acc = accuracy_of(gps_raw(fix=mavlink.GPS_FIX_TYPE_RTK_FIXED, h_acc=20, v_acc=30))
    assert (acc.sigma_m, acc.fix_type) == (0.02, mavlink.GPS_FIX_TYPE_RTK_FIXED)


def test_a_zero_h_acc_beside_other_accuracies_is_a_reported_zero() -> None:
    acc = accuracy_of(gps_raw(eph=70, h_acc=0, v_acc=500, vel_acc=50))
    assert (acc.sigma_m, acc.source) == (0.0, AccuracySource.H_ACC)


def test_without_the_accuracy_extensions_eph_is_read_as_centimetres() -> None:
    acc = accuracy_of(gps_raw(eph=120))
    assert (acc.sigma_m, acc.source) == (1.2, AccuracySource.EPH)


def test_neither_h_acc_nor_a_known_eph_is_no_accuracy() -> None:
    acc = accuracy_of(gps_raw(eph=0xFFFF))
    assert (acc.sigma_m, acc.source) == (0.0, AccuracySource.NONE)


def test_a_mavlink1_gps_raw_int_has_no_h_acc() -> None:
    v1 = mavlink.MAVLink(None, 1, 1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    msg = mavlink.MAVLink_gps_raw_int_message(1_000_000, 3, 0, 0, 0, 90, 100, 0, 0, 12)
    parsed = mavlink.MAVLink(None).parse_char(msg.pack(v1))
    acc = accuracy_of(parsed)
    assert (acc.sigma_m, acc.source) == (0.9, AccuracySource.EPH)
