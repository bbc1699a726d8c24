"""ChannelCodec.encode_datagrams: its frames are encode()'s, byte for byte and in sequence
order, and they are cut into datagrams exactly at MAX_DATAGRAM_BYTES, signed or not."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.unit.vehicle_sim.autopilot.test_telemetry_datagrams import KEY, telemetry_messages
from vehicle_sim.codec import MAX_DATAGRAM_BYTES, ChannelCodec, OutMsg, SigningConfig


def _frames_one_by_one(codec: ChannelCodec, msgs: list[OutMsg]) -> list[bytes]:
    return [codec.encode(m) for m in msgs]


def test_datagrams_are_encode_s_frames_cut_at_the_limit() -> None:
    msgs = telemetry_messages() * 9
    for seq in (0, 200):
        ours, ref = ChannelCodec(7, 1), ChannelCodec(7, 1)
        ours.seq = ref.seq = seq
        grams = ours.encode_datagrams(msgs)
        frames = _frames_one_by_one(ref, msgs)
        assert b"".join(grams) == b"".join(frames)
        assert ours.seq == ref.seq
        # The same cut as filling each datagram until the next frame would not fit.
        want: list[bytes] = []
        buf = b""
        for f in frames:
            if buf and len(buf) + len(f) > MAX_DATAGRAM_BYTES:
                want.append(buf)
                buf = b""
            buf += f
        want.append(buf)
        assert grams == want


def test_signed_datagrams_parse_back() -> None:
    msgs = [m for m in telemetry_messages()
            if m.cls is not mavlink.MAVLink_autopilot_version_message]
    codec = ChannelCodec(7, 1, SigningConfig(KEY))
    grams = codec.encode_datagrams(msgs)
    parser = ChannelCodec(255, 190, SigningConfig(KEY))
    got = [m.get_type() for g in grams for m in parser.parse_datagram(g)]
    assert got == [m.to_message().get_type() for m in msgs]
