"""The vehicle's lean MAVLink decoder: on every message id it decodes itself it builds the same
message objects as pymavlink's parser (fields, header, buffers), and on anything else, corrupted
or signed or MAVLink 1 input included, the channel's result and counters are pymavlink's."""

from __future__ import annotations

import random
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.crc import mavlink_crc
from vehicle_sim import codec
from vehicle_sim.autopilot.messages import HANDLERS
from vehicle_sim.codec import LEAN_DECODE_IDS, ChannelCodec, RxCounters, lean_decode

KEY = bytes(range(32))

_INT_RANGES = {
    "uint8_t": (0, 0xFF), "int8_t": (-0x80, 0x7F), "uint16_t": (0, 0xFFFF),
    "int16_t": (-0x8000, 0x7FFF), "uint32_t": (0, 0xFFFFFFFF),
    "int32_t": (-0x80000000, 0x7FFFFFFF), "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def _value(rng: random.Random, ftype: str, zero: bool) -> Any:
    if zero:
        return 0.0 if ftype in ("float", "double") else 0
    if ftype == "float":
        choice = rng.random()
        if choice < 0.05:
            return float("nan")
        return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e6, 1e6)))[0]
    if ftype == "double":
        return rng.uniform(-1e9, 1e9)
    lo, hi = _INT_RANGES[ftype]
    return rng.choice([lo, hi, 0, rng.randint(lo, hi)])


def random_message(cls: type[Any], rng: random.Random) -> Any:
    """An instance of cls with random field values (some zero, so MAVLink 2 truncates)."""
    wire = list(cls.ordered_fieldnames)
    args: list[Any] = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        count = cls.array_lengths[wire.index(name)]
        zero = rng.random() < 0.3
        if ftype == "char":
            n = 0 if zero else rng.randint(1, max(count, 1))
            args.append(bytes(rng.choice(b"ABCxyz_019") for _ in range(n)))
        elif count:
            args.append([_value(rng, ftype, zero) for _ in range(count)])
        else:
            args.append(_value(rng, ftype, zero))
    return cls(*args)


def frame_of(msg: Any, seq: int = 0, sysid: int = 255, compid: int = 190,
             key: bytes | None = None) -> bytes:
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = seq
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 1
        mav.signing.timestamp = ChannelCodec(1, 1, codec.SigningConfig(key))._mav.signing.timestamp
    return bytes(msg.pack(mav))


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and bool(a == b)


def assert_same_message(ours: Any, theirs: Any) -> None:
    assert type(ours) is type(theirs)
    assert ours.get_type() == theirs.get_type()
    for name in theirs.fieldnames:
        assert _same_value(getattr(ours, name), getattr(theirs, name)), name
    for attr in ("_signed", "_link_id", "_msgbuf", "_payload", "_crc", "_fieldnames", "_type",
                 "_instances", "_instance_field"):
        a, b = getattr(ours, attr), getattr(theirs, attr)
        assert type(a) is type(b) and a == b, attr
    assert vars(ours._header) == vars(theirs._header)
    assert list(vars(ours)) == list(vars(theirs))
    assert ours.get_srcSystem() == theirs.get_srcSystem()
    assert ours.get_srcComponent() == theirs.get_srcComponent()
    assert ours.get_seq() == theirs.get_seq()


def pymavlink_parse(data: bytes) -> list[Any]:
    mav = mavlink.MAVLink(None, 1, 1)
    mav.robust_parsing = True
    return mav.parse_buffer(data) or []


def test_the_lean_set_is_what_the_autopilots_handle() -> None:
    assert {mavlink.mavlink_map[m].msgname for m in LEAN_DECODE_IDS} == set(HANDLERS)


@pytest.mark.parametrize("mid", sorted(LEAN_DECODE_IDS),
                         ids=lambda m: mavlink.mavlink_map[m].msgname)
def test_lean_decode_builds_pymavlink_s_messages(mid: int) -> None:
    rng = random.Random(mid)
    cls = mavlink.mavlink_map[mid]
    for i in range(60):
        frame = frame_of(random_message(cls, rng), seq=i * 7 % 256,
                         sysid=rng.randint(1, 255), compid=rng.randint(0, 255))
        ours = lean_decode(frame)
        assert ours is not None and len(ours) == 1
        (theirs,) = pymavlink_parse(frame)
        assert_same_message(ours[0], theirs)


@pytest.mark.parametrize("mid", sorted(LEAN_DECODE_IDS),
                         ids=lambda m: mavlink.mavlink_map[m].msgname)
def test_lean_decode_pads_and_cuts_payloads_as_pymavlink(mid: int) -> None:
    """A payload shorter than the struct (a sender's older definition) or longer (extension
    fields this dialect lacks), with a good CRC."""
    cls = mavlink.mavlink_map[mid]
    rng = random.Random(1000 + mid)
    full = frame_of(random_message(cls, rng))
    payload = full[10:-2]
    for body in (payload[:1], payload[: max(len(payload) // 2, 1)], payload + b"\x07\x00\x09",
                 b""):
        header = bytes((0xFD, len(body), 0)) + full[3:10]
        crc = mavlink_crc(header[1:] + body, int(cls.crc_extra))
        frame = header + body + struct.pack("<H", crc)
        (theirs,) = pymavlink_parse(frame)
        if theirs.get_type() == "BAD_DATA":
            assert lean_decode(frame) is None
            continue
        ours = lean_decode(frame)
        assert ours is not None and len(ours) == 1
        assert_same_message(ours[0], theirs)


def _all_lean_frames(rng: random.Random) -> list[bytes]:
    return [frame_of(random_message(mavlink.mavlink_map[m], rng), seq=k % 256)
            for k, m in enumerate(sorted(LEAN_DECODE_IDS))]


def _reference_codec(monkeypatch: pytest.MonkeyPatch, data: bytes,
                     signing: codec.SigningConfig | None = None) -> tuple[list[Any], RxCounters]:
    with monkeypatch.context() as m:
        m.setattr(codec, "lean_decode", lambda _data: None)
        ref = ChannelCodec(1, 1, signing)
        return ref.parse_datagram(data), ref.rx


def _assert_channel_same(monkeypatch: pytest.MonkeyPatch, data: bytes,
                         signing: codec.SigningConfig | None = None) -> None:
    want, want_rx = _reference_codec(monkeypatch, data, signing)
    ours = ChannelCodec(1, 1, signing)
    got = ours.parse_datagram(data)
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert_same_message(a, b)
    assert ours.rx == want_rx


def test_a_datagram_of_many_frames_is_decoded_whole(monkeypatch: pytest.MonkeyPatch) -> None:
    frames = _all_lean_frames(random.Random(5))
    data = b"".join(frames)
    got = lean_decode(data)
    assert got is not None and len(got) == len(frames)
    _assert_channel_same(monkeypatch, data)


def test_corrupted_input_gives_pymavlink_s_result_and_counts(
        monkeypatch: pytest.MonkeyPatch) -> None:
    rng = random.Random(9)
    frames = _all_lean_frames(rng)
    other = frame_of(mavlink.MAVLink_gps_raw_int_message(1, 3, 2, 3, 4, 5, 6, 7, 8, 9))
    mav1 = mavlink.MAVLink(None, 255, 190)
    mav1.WIRE_PROTOCOL_VERSION = "1.0"
    v1 = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav1, force_mavlink1=True))
    signed = frame_of(random_message(mavlink.MAVLink_heartbeat_message, rng), key=KEY)
    cases: list[bytes] = [b"", b"\xfd", b"\x00\x01\x02", other, v1, signed,
                          frames[0] + other, other + frames[1], frames[2] + b"\xfd\x09"]
    for _ in range(400):
        data = bytearray(b"".join(rng.sample(frames, rng.randint(1, 3))))
        kind = rng.random()
        if kind < 0.4:  # flip a bit
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
        elif kind < 0.6:  # cut it short
            data = data[: rng.randrange(len(data))]
        elif kind < 0.8:  # garbage before or after
            junk = bytes(rng.randrange(256) for _ in range(rng.randint(1, 12)))
            data = bytearray(junk) + data if rng.random() < 0.5 else data + junk
        else:  # a wrong length byte
            data[1] = rng.randrange(256)
        cases.append(bytes(data))
    for data in cases:
        _assert_channel_same(monkeypatch, data)


def test_a_signed_channel_never_takes_the_lean_path(monkeypatch: pytest.MonkeyPatch) -> None:
    signing = codec.SigningConfig(KEY)
    unsigned = frame_of(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    calls: list[bytes] = []
    monkeypatch.setattr(codec, "lean_decode", calls.append)
    ours = ChannelCodec(1, 1, signing)
    assert ours.parse_datagram(unsigned) == []
    assert ours.rx.unsigned == 1 and not calls
