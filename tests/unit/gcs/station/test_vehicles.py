"""The vehicle table joins a long STATUSTEXT's chunks (MAVLink 2's id and chunk_seq) into one
line, as PX4 and link-sim send texts longer than 50 characters, and stays bounded when a last
chunk never comes."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.transport import VehicleKey
from gcs.station.vehicles import MAX_PENDING_STATUSTEXTS, VehicleTable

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
