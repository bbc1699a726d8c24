"""The vehicle's MAVLink framing: lean frames equal pymavlink's, and the hardened parser drops
and counts every kind of bad input."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot import telemetry
from vehicle_sim.autopilot.streams import STREAMABLE
from vehicle_sim.codec import MAX_DATAGRAM_BYTES, ChannelCodec, OutMsg, SigningConfig
from vehicle_sim.world import World, WorldConfig

KEY = bytes(range(32))


def telemetry_messages() -> list[OutMsg]:
    w = World(np.array([[3.0, 4.0]]), WorldConfig(channel_count=1), log=lambda _t: None)
    ap = w.autopilots[0]
    w.tick()
    msgs = [telemetry.build(ap, m) for m in sorted(STREAMABLE)] + [telemetry.autopilot_version(ap)]
    ap.statustext(mavlink.MAV_SEVERITY_INFO, "hello")
    ap.outbox.append((0, OutMsg(mavlink.MAVLink_command_ack_message, 400, 0, 0, 0, 255, 190)))
    ap.outbox.append((0, ap.params.value_message(0)))
    return msgs + [m for _channel, m in ap.outbox]


@pytest.mark.parametrize("msg", telemetry_messages(), ids=lambda m: m.cls.msgname)
def test_lean_frame_equals_pymavlink(msg: OutMsg) -> None:
    codec = ChannelCodec(7, 1)
    mav = mavlink.MAVLink(None, 7, 1)
    for seq in (0, 1, 255):
        codec.seq = seq
        mav.seq = seq
        assert codec.encode(msg) == msg.to_message().pack(mav)


def test_frames_share_datagrams_up_to_the_limit() -> None:
    """Frames are packed into as few datagrams as fit: every datagram but the last holds as
    many whole frames as MAX_DATAGRAM_BYTES takes, and the frames arrive in order."""
    heartbeat = OutMsg(mavlink.MAVLink_heartbeat_message, 2, 12, 1, 0, 3, 3)
    frame_bytes = len(ChannelCodec(1, 1).encode(heartbeat))
    per_datagram = MAX_DATAGRAM_BYTES // frame_bytes
    assert per_datagram > 1  # several frames fit one datagram
    count = 200
    grams = ChannelCodec(1, 1).encode_datagrams([heartbeat] * count)
    full, rest = divmod(count, per_datagram)
    assert [len(g) for g in grams] == [per_datagram * frame_bytes] * full + (
        [rest * frame_bytes] if rest else [])
    parser = ChannelCodec(255, 190)
    per_gram = [parser.parse_datagram(g) for g in grams]
    assert [len(msgs) for msgs in per_gram] == [per_datagram] * full + ([rest] if rest else [])
    seqs = [m.get_seq() for msgs in per_gram for m in msgs]
    assert seqs == [k & 0xFF for k in range(count)]


def client_frame(msg: object, signing_key: bytes | None = None) -> bytes:
    mav = mavlink.MAVLink(None, 255, 190)
    if signing_key is not None:
        mav.signing.secret_key = signing_key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 1
        vehicle = ChannelCodec(1, 1, SigningConfig(signing_key))
        mav.signing.timestamp = vehicle.link.mav.signing.timestamp
    return bytes(msg.pack(mav))  # type: ignore[attr-defined]


def hb() -> object:
    return mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)


def test_parser_counts_each_kind_of_bad_input() -> None:
    codec = ChannelCodec(1, 1)
    good = client_frame(hb())
    assert len(codec.parse_datagram(good)) == 1
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    wrong_len = bytearray(good)
    wrong_len[1] = max(wrong_len[1] - 2, 0)
    mav1 = mavlink.MAVLink(None, 255, 190)
    v1 = bytes(hb().pack(mav1, force_mavlink1=True))  # type: ignore[attr-defined]
    unknown = bytearray(good)
    unknown[7] = 0xF0  # an id no dialect defines
    unknown[8] = 0xFF
    assert codec.parse_datagram(bytes(bad_crc)) == []
    assert codec.parse_datagram(good[:7]) == []
    assert codec.parse_datagram(v1) == []
    assert codec.parse_datagram(bytes(unknown)) == []
    assert codec.parse_datagram(b"\x00\x01garbage") == []
    rx = codec.rx
    drops = rx.dropped_by_reason
    assert drops["truncated"] == 1 and drops["mavlink1"] == 1 and drops["unknown_id"] == 1
    assert drops["bad_data"] >= 2
    codec.parse_datagram(bytes(wrong_len))
    assert rx.dropped >= 6
    # a truncated frame never swallows the next datagram
    assert len(codec.parse_datagram(good)) == 1
    assert rx.messages_in == 2


def test_random_bytes_yield_nothing_every_drop_has_a_reason_and_the_channel_recovers() -> None:
    rng = random.Random(3)
    codec = ChannelCodec(1, 1)
    good = client_frame(hb())
    rx = codec.rx
    for _ in range(3000):
        n = rng.randrange(0, 300)
        data = bytes(rng.getrandbits(8) for _ in range(n))
        if rng.random() < 0.5 and n > 2:
            data = b"\xfd" + data[1:]
        dropped = rx.dropped
        assert codec.parse_datagram(data) == []
        assert rx.dropped > dropped or not data  # every non-empty datagram counts as a drop
        assert len(codec.parse_datagram(good)) == 1  # ... and the next datagram still decodes
    assert rx.datagrams_in == 6000 and rx.messages_in == 3000
    assert sum(rx.dropped_by_reason.values()) == rx.dropped  # every drop has a reason
    assert {"bad_data", "truncated"} <= set(rx.dropped_by_reason)
    # Garbage without a frame marker in front of a frame, in one datagram: skipped, resynced.
    noise = bytes(b for b in (rng.getrandbits(8) for _ in range(200))
                  if b not in (mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2))
    bad_prefix = rx.dropped_by_reason["bad_data"]  # pymavlink's "Bad prefix"
    msgs = codec.parse_datagram(noise + good)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.dropped_by_reason["bad_data"] == bad_prefix + 1


def test_signing_drops_unsigned_and_wrongly_signed_frames() -> None:
    codec = ChannelCodec(1, 1, SigningConfig(KEY))
    assert codec.parse_datagram(client_frame(hb())) == []
    assert codec.parse_datagram(client_frame(hb(), bytes(32))) == []
    assert len(codec.parse_datagram(client_frame(hb(), KEY))) == 1
    assert codec.rx.dropped_by_reason == {"unsigned": 1, "signature": 1}
    # outgoing frames are signed
    frame = codec.encode(OutMsg(mavlink.MAVLink_heartbeat_message, 2, 12, 1, 0, 3, 3))
    assert frame[2] & mavlink.MAVLINK_IFLAG_SIGNED


def test_nan_fields_encode_and_decode_back() -> None:
    codec = ChannelCodec(1, 1)
    m = OutMsg(mavlink.MAVLink_attitude_message, 1234, math.nan, 0.5, math.nan, -1.25, 0.0, 2.0)
    frame = codec.encode(m)
    assert frame == m.to_message().pack(mavlink.MAVLink(None, 1, 1))
    decoded = mavlink.MAVLink(None, 255, 190).parse_buffer(frame)
    assert decoded is not None and len(decoded) == 1
    att = decoded[0]
    assert att.get_type() == "ATTITUDE"
    assert math.isnan(att.roll) and math.isnan(att.yaw)
    assert (att.time_boot_ms, att.pitch, att.rollspeed, att.pitchspeed, att.yawspeed) == (
        1234, 0.5, -1.25, 0.0, 2.0)
