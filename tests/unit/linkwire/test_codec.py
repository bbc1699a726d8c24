"""linkwire.codec against pymavlink, the reference, through both programs' codecs (the station's
PeerCodec, link-sim's ChannelCodec).

- decode: on every message type of the dialect, and on datagrams of several frames mixing every
  type either side's plans hold (trailing-zero-trimmed payloads, short and long payloads, unknown
  ids, a frame cut at the datagram's end), the same messages (type, fields, buffers, CRC,
  header) as pymavlink's parser;
- encode: on every message type either side writes, byte for byte pymavlink's `pack`;
- anything unusual (corrupted, signed, MAVLink 1 input) is left to pymavlink's parser, so the
  result and the drop counts, under one set of reason names, are pymavlink's.
"""

from __future__ import annotations

import random
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.codec import PeerCodec
from linkwire import codec
from linkwire.codec import (
    HEADER,
    HEADER_BYTES,
    MAGIC,
    PLANS,
    CodecStats,
    DropReason,
    LinkCodec,
    encode,
    frame,
    read_datagram,
    trimmed,
)
from linkwire.crc import mavlink_crc
from vehicle_sim import codec as sim_codec
from vehicle_sim.autopilot.messages import HANDLERS
from vehicle_sim.codec import LEAN_DECODE_IDS, LEAN_PLANS, ChannelCodec, OutMsg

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


def random_fields(cls: type[Any], rng: random.Random, zero_share: float = 0.3,
                  zeros_at_end: bool = False) -> list[Any]:
    """Random field values of cls in declaration order (some zero, so MAVLink 2 trims; with
    zeros_at_end the last two declared fields zero)."""
    wire = list(cls.ordered_fieldnames)
    args: list[Any] = []
    for k, (name, ftype) in enumerate(zip(cls.fieldnames, cls.fieldtypes, strict=True)):
        count = cls.array_lengths[wire.index(name)]
        zero = rng.random() < zero_share or (zeros_at_end and k >= len(cls.fieldnames) - 2)
        if ftype == "char":
            n = 0 if zero else rng.randint(1, max(count, 1))
            args.append(bytes(rng.choice(b"ABCxyz_019") for _ in range(n)))
        elif count:
            args.append([_value(rng, ftype, zero) for _ in range(count)])
        else:
            args.append(_value(rng, ftype, zero))
    return args


def random_message(cls: type[Any], rng: random.Random, zeros_at_end: bool = False) -> Any:
    """An instance of cls with random field values (some zero, so MAVLink 2 truncates)."""
    return cls(*random_fields(cls, rng, zeros_at_end=zeros_at_end))


def frame_of(msg: Any, seq: int = 0, sysid: int = 255, compid: int = 190,
             key: bytes | None = None) -> bytes:
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = seq
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 1
        mav.signing.timestamp = ChannelCodec(
            1, 1, sim_codec.SigningConfig(key)).link.mav.signing.timestamp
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
    for name in theirs._fieldnames:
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


def assert_same_messages(ours: list[Any], theirs: list[Any]) -> None:
    assert [m.get_type() for m in ours] == [m.get_type() for m in theirs]
    for a, b in zip(ours, theirs, strict=True):
        if a.get_type().startswith("UNKNOWN_"):
            assert a.get_msgbuf() == b.get_msgbuf()
        else:
            assert_same_message(a, b)


def pymavlink_parse(data: bytes) -> list[Any]:
    mav = mavlink.MAVLink(None, 1, 1)
    mav.robust_parsing = True
    return list(mav.parse_buffer(data) or [])


#: Every message type of the dialect; the station's reader decodes all of them itself.
ALL_TYPES = sorted(mavlink.mavlink_map)
#: The types the station's writer packs itself (no arrays, no strings).
STATION_WRITES = sorted(m for m, plan in PLANS.items() if plan.wire_attrs is not None)


def _name(msg_id: int) -> str:
    return str(mavlink.mavlink_map[msg_id].msgname)


# --- the wire constants --------------------------------------------------------------------------
def test_the_header_and_magic_are_mavlink_2_s() -> None:
    assert MAGIC == 0xFD and HEADER_BYTES == 10 == mavlink.HEADER_LEN_V2
    hb = frame_of(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), seq=9, sysid=3,
                  compid=1)
    assert HEADER.unpack_from(hb) == (0xFD, 9, 0, 0, 9, 3, 1, 0, 0)


def test_the_drop_reasons_are_the_names_the_station_publishes() -> None:
    assert {r.value for r in DropReason} == {
        "unparseable", "bad_data", "unknown_id", "mavlink1", "unsigned", "signature",
        "truncated"}
    stats = CodecStats()
    stats.drop(DropReason.MAVLINK1)
    assert stats.dropped_by_reason == {"mavlink1": 1}
    assert type(next(iter(stats.dropped_by_reason))) is str  # plain JSON keys
    total = CodecStats()
    total.add(stats)
    total.add(stats)
    assert total.dropped == 2 and total.dropped_by_reason == {"mavlink1": 2}


# --- decode, one frame ---------------------------------------------------------------------------
def test_the_station_s_everyday_messages_have_a_plan() -> None:
    for name in ("HEARTBEAT", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE",
                 "SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "COMMAND_ACK"):
        assert getattr(mavlink, f"MAVLINK_MSG_ID_{name}") in STATION_WRITES
    assert len(STATION_WRITES) > 100
    assert set(PLANS) == set(mavlink.mavlink_map)


def test_the_lean_set_is_what_the_autopilots_handle() -> None:
    assert {mavlink.mavlink_map[m].msgname for m in LEAN_DECODE_IDS} == set(HANDLERS)
    assert set(LEAN_PLANS) == LEAN_DECODE_IDS


@pytest.mark.parametrize("zeros_at_end", [False, True])
def test_every_type_decodes_as_pymavlink_decodes_it(zeros_at_end: bool) -> None:
    rng = random.Random(7)
    for msg_id in ALL_TYPES:
        for _ in range(3):
            data = frame_of(random_message(mavlink.mavlink_map[msg_id], rng, zeros_at_end),
                            seq=rng.randrange(256), sysid=rng.randint(1, 255),
                            compid=rng.randint(0, 255))
            theirs = pymavlink_parse(data)
            ours = read_datagram(data)
            assert ours is not None and len(ours) == 1 == len(theirs), _name(msg_id)
            assert_same_message(ours[0], theirs[0])
            station = PeerCodec().parse(data)
            assert_same_messages(station, theirs)
            vehicle = ChannelCodec(1, 1)
            assert_same_messages(vehicle.parse_datagram(data), theirs)
            assert vehicle.rx.dropped == 0


@pytest.mark.parametrize("mid", sorted(LEAN_DECODE_IDS), ids=_name)
def test_the_vehicle_s_reader_builds_pymavlink_s_messages(mid: int) -> None:
    rng = random.Random(mid)
    cls = mavlink.mavlink_map[mid]
    for i in range(60):
        data = frame_of(random_message(cls, rng), seq=i * 7 % 256,
                        sysid=rng.randint(1, 255), compid=rng.randint(0, 255))
        ours = read_datagram(data, LEAN_PLANS)
        assert ours is not None and len(ours) == 1
        (theirs,) = pymavlink_parse(data)
        assert_same_message(ours[0], theirs)


def _with_payload(full: bytes, body: bytes, crc_extra: int) -> bytes:
    header = bytes((0xFD, len(body), 0)) + full[3:10]
    crc = mavlink_crc(header[1:] + body, crc_extra)
    return header + body + struct.pack("<H", crc)


@pytest.mark.parametrize("mid", ALL_TYPES, ids=_name)
def test_short_and_long_payloads_decode_as_pymavlink(mid: int) -> None:
    """A payload shorter than the struct (trimmed zeros, a sender's older definition) or
    longer (extension fields this dialect lacks), with a good CRC."""
    cls = mavlink.mavlink_map[mid]
    rng = random.Random(1000 + mid)
    full = frame_of(random_message(cls, rng))
    payload = full[10:-2]
    longer = (payload + b"\x07\x00\x09")[:255]
    for body in (payload[:1], payload[: max(len(payload) // 2, 1)], longer, b""):
        data = _with_payload(full, body, int(cls.crc_extra))
        (theirs,) = pymavlink_parse(data)
        plans = (codec.PLANS, LEAN_PLANS) if mid in LEAN_DECODE_IDS else (codec.PLANS,)
        for table in plans:
            if theirs.get_type() == "BAD_DATA":
                assert read_datagram(data, table) is None
                continue
            ours = read_datagram(data, table)
            assert ours is not None and len(ours) == 1
            assert_same_message(ours[0], theirs)


def test_a_wrong_crc_extra_is_a_bad_crc() -> None:
    cls = mavlink.MAVLink_home_position_message
    full = frame_of(random_message(cls, random.Random(3)))
    data = _with_payload(full, full[10:-2], (int(cls.crc_extra) + 1) % 256)
    assert read_datagram(data) is None
    station, vehicle = PeerCodec(), ChannelCodec(1, 1)
    assert station.parse(data) == [] == vehicle.parse_datagram(data)
    assert station.stats.dropped_by_reason == {"bad_data": 1} == vehicle.rx.dropped_by_reason


# --- decode, datagrams of several frames ---------------------------------------------------------
def _both_paths_give_pymavlink_s(data: bytes) -> None:
    """The station's and link-sim's codecs, lean and plain, give pymavlink's messages (link-sim
    drops UNKNOWN ones and counts them), with the same counts lean or plain."""
    theirs = [m for m in pymavlink_parse(data)  # MAVLink 2 messages, UNKNOWN ones too
              if m.get_type() != "BAD_DATA" and m.get_msgbuf()[:1] == b"\xfd"]
    known = [m for m in theirs if not m.get_type().startswith("UNKNOWN_")]
    for make in (PeerCodec, lambda: ChannelCodec(1, 1)):
        lean, plain = make(), make()
        lean_link = lean if isinstance(lean, PeerCodec) else lean.link
        plain_link = plain if isinstance(plain, PeerCodec) else plain.link
        plain_link.lean = False
        got, ref = lean_link.parse(data), plain_link.parse(data)
        assert_same_messages(got, ref)
        assert lean_link.stats == plain_link.stats
        if isinstance(lean, PeerCodec):
            assert_same_messages(got, theirs)
        else:
            assert_same_messages(got, known)


def test_statustext_then_home_position_in_one_datagram() -> None:
    sender = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    msgs = [
        mavlink.MAVLink_statustext_message(6, b"Takeoff detected", 0, 0),
        mavlink.MAVLink_home_position_message(473977420, 85455940, 488000, 0, 0, 0,
                                              [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0),
    ]
    data = b"".join(m.pack(sender) for m in msgs)
    theirs = pymavlink_parse(data)
    ours = read_datagram(data)
    assert ours is not None
    assert_same_messages(ours, theirs)
    assert [m.get_type() for m in PeerCodec().parse(data)] == ["STATUSTEXT", "HOME_POSITION"]
    vehicle = ChannelCodec(1, 1)  # neither is of the vehicle's lean set: pymavlink reads both
    assert read_datagram(data, LEAN_PLANS) is None
    assert [m.get_type() for m in vehicle.parse_datagram(data)] == [
        "STATUSTEXT", "HOME_POSITION"]
    assert vehicle.rx.dropped == 0 and vehicle.rx.messages_in == 2
    _both_paths_give_pymavlink_s(data)


def test_a_datagram_of_several_frames_with_a_string_type_among_them() -> None:
    sender = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    msgs = [
        mavlink.MAVLink_heartbeat_message(2, 12, 81, 0, 4, 3),
        mavlink.MAVLink_statustext_message(6, b"Takeoff detected", 0, 0),
        mavlink.MAVLink_local_position_ned_message(1234, 1.5, -2.25, -10.0, 0.1, 0.2, 0.0),
        mavlink.MAVLink_home_position_message(473977420, 85455940, 488000, 0, 0, 0,
                                              [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0),
    ]
    data = b"".join(m.pack(sender) for m in msgs)
    ours = read_datagram(data)
    theirs = pymavlink_parse(data)
    assert ours is not None and len(ours) == len(theirs) == 4
    for a, b in zip(ours, theirs, strict=True):
        assert_same_message(a, b)
    _both_paths_give_pymavlink_s(data)


def _frames(msg_ids: list[int], rng: random.Random) -> list[bytes]:
    return [frame_of(random_message(mavlink.mavlink_map[m], rng, rng.random() < 0.5),
                     seq=k % 256, sysid=rng.randint(1, 255), compid=rng.randint(0, 255))
            for k, m in enumerate(msg_ids)]


def test_one_datagram_of_every_type_of_the_dialect() -> None:
    frames = _frames(ALL_TYPES, random.Random(5))
    data = b"".join(frames)
    got = read_datagram(data)
    assert got is not None and len(got) == len(frames)
    assert_same_messages(got, pymavlink_parse(data))
    _both_paths_give_pymavlink_s(data)


def test_one_datagram_of_the_vehicle_s_types_is_read_whole() -> None:
    frames = _frames(sorted(LEAN_DECODE_IDS), random.Random(5))
    data = b"".join(frames)
    got = read_datagram(data, LEAN_PLANS)
    assert got is not None and len(got) == len(frames)
    _both_paths_give_pymavlink_s(data)


def _unknown_id_frame(rng: random.Random) -> bytes:
    f = bytearray(frame_of(random_message(mavlink.MAVLink_attitude_message, rng)))
    f[7], f[8], f[9] = 0x34, 0x12, 0x00  # id 0x1234: no such message (the CRC no longer fits)
    return bytes(f)


def test_random_mixes_of_every_type_either_side_reads() -> None:
    """Datagrams of 2-8 frames mixing the vehicle's and the station's types, trimmed or not,
    with now and then an unknown id or a frame cut at the datagram's end."""
    rng = random.Random(17)
    pool = ALL_TYPES + sorted(LEAN_DECODE_IDS) * 5
    for _ in range(300):
        parts = _frames(rng.sample(pool, rng.randint(2, 8)), rng)
        kind = rng.random()
        if kind < 0.15:
            parts.insert(rng.randrange(len(parts) + 1), _unknown_id_frame(rng))
        elif kind < 0.3:
            parts[-1] = parts[-1][: rng.randrange(1, len(parts[-1]))]
        data = b"".join(parts)
        _both_paths_give_pymavlink_s(data)


def test_a_frame_cut_at_the_datagram_s_end_is_dropped_and_never_joined() -> None:
    rng = random.Random(23)
    whole = _frames([mavlink.MAVLINK_MSG_ID_STATUSTEXT, mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                     mavlink.MAVLINK_MSG_ID_COMMAND_LONG], rng)
    for station in (PeerCodec(), ChannelCodec(1, 1)):
        parse = station.parse if isinstance(station, PeerCodec) else station.parse_datagram
        stats = station.stats if isinstance(station, PeerCodec) else station.rx
        cut = whole[0] + whole[1] + whole[2][:9]
        assert [m.get_type() for m in parse(cut)] == ["STATUSTEXT", "HOME_POSITION"]
        assert stats.dropped_by_reason == {"truncated": 1}
        # the rest of the cut frame, and then a whole datagram: nothing is joined
        rest = parse(whole[2][9:])
        assert rest == []
        assert [m.get_type() for m in parse(b"".join(whole))] == [
            "STATUSTEXT", "HOME_POSITION", "COMMAND_LONG"]


def test_an_unknown_id_among_known_frames() -> None:
    rng = random.Random(29)
    known = _frames([mavlink.MAVLINK_MSG_ID_STATUSTEXT, mavlink.MAVLINK_MSG_ID_HEARTBEAT], rng)
    data = known[0] + _unknown_id_frame(rng) + known[1]
    assert read_datagram(data) is None
    station = PeerCodec()
    assert [m.get_type() for m in station.parse(data)] == [
        "STATUSTEXT", "UNKNOWN_4660", "HEARTBEAT"]
    assert station.stats.dropped == 0
    vehicle = ChannelCodec(1, 1)
    assert [m.get_type() for m in vehicle.parse_datagram(data)] == ["STATUSTEXT", "HEARTBEAT"]
    assert vehicle.rx.dropped_by_reason == {"unknown_id": 1}
    _both_paths_give_pymavlink_s(data)


# --- unusual input -------------------------------------------------------------------------------
def _frame() -> bytearray:
    sender = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    return bytearray(mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(sender))


def _signed_frame() -> bytes:
    sender = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    sender.signing.secret_key = bytes(32)
    sender.signing.sign_outgoing = True
    return bytes(mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(sender))


def _v1_frame() -> bytes:
    from pymavlink.dialects.v10 import ardupilotmega as mavlink1  # noqa: PLC0415

    sender = mavlink1.MAVLink(None, srcSystem=3, srcComponent=1)
    return bytes(mavlink1.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(sender))


def _bad_crc() -> bytes:
    f = _frame()
    f[-1] ^= 0xFF
    return bytes(f)


def _unknown_id() -> bytes:
    f = _frame()
    f[7], f[8], f[9] = 0x34, 0x12, 0x00  # id 0x1234: no such message (the CRC no longer fits)
    return bytes(f)


BAD = {
    "empty": b"",
    "bad CRC": _bad_crc(),
    "truncated": bytes(_frame()[:-3]),
    "trailing bytes": bytes(_frame()) + b"\x00\x01",
    "MAVLink 1": _v1_frame(),
    "signed": _signed_frame(),
    "unknown incompat flag": bytes(_frame()[:2]) + b"\x02" + bytes(_frame()[3:]),
    "unknown id": _unknown_id(),
    "noise": bytes(range(40)),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_unusual_input_is_left_to_pymavlink_and_counted_as_before(name: str) -> None:
    data = BAD[name]
    if data:
        assert read_datagram(data) is None
        assert read_datagram(data, LEAN_PLANS) is None
    lean, plain = PeerCodec(), PeerCodec()
    plain.lean = False
    assert [m.to_dict() for m in lean.parse(data)] == [m.to_dict() for m in plain.parse(data)]
    assert lean.stats == plain.stats
    _both_paths_give_pymavlink_s(data)


def test_the_lean_path_is_off_with_a_signing_key() -> None:
    assert PeerCodec().lean and not PeerCodec(signing_key=bytes(range(32))).lean
    assert ChannelCodec(1, 1).link.lean
    assert not ChannelCodec(1, 1, sim_codec.SigningConfig(KEY)).link.lean


def _assert_channel_same(data: bytes, signing: sim_codec.SigningConfig | None = None) -> None:
    ref = ChannelCodec(1, 1, signing)
    ref.link.lean = False
    want = ref.parse_datagram(data)
    ours = ChannelCodec(1, 1, signing)
    got = ours.parse_datagram(data)
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert_same_message(a, b)
    assert ours.rx == ref.rx


def _all_lean_frames(rng: random.Random) -> list[bytes]:
    return [frame_of(random_message(mavlink.mavlink_map[m], rng), seq=k % 256)
            for k, m in enumerate(sorted(LEAN_DECODE_IDS))]


def test_corrupted_input_gives_pymavlink_s_result_and_counts() -> None:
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
        _assert_channel_same(data)
        _both_paths_give_pymavlink_s(data)


def test_a_signed_channel_never_takes_the_lean_path(monkeypatch: pytest.MonkeyPatch) -> None:
    signing = sim_codec.SigningConfig(KEY)
    unsigned = frame_of(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    calls: list[bytes] = []
    monkeypatch.setattr(codec, "read_datagram", lambda data, _plans: calls.append(data))
    ours = ChannelCodec(1, 1, signing)
    assert ours.parse_datagram(unsigned) == []
    assert ours.rx.dropped_by_reason == {"unsigned": 1} and not calls
    station = PeerCodec(signing_key=KEY)
    assert station.parse(unsigned) == [] and not calls
    assert station.stats.dropped_by_reason == {"unsigned": 1}


def test_both_codecs_count_the_same_input_under_the_same_names() -> None:
    good = frame_of(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    inputs = [BAD["bad CRC"], BAD["truncated"], BAD["MAVLink 1"], BAD["noise"], good]
    station, vehicle = PeerCodec(), ChannelCodec(1, 1)
    for data in inputs:
        station.parse(data)
        vehicle.parse_datagram(data)
    assert station.stats == vehicle.rx
    assert station.stats.dropped_by_reason == {"bad_data": 2, "truncated": 1, "mavlink1": 1}
    signed_station = PeerCodec(signing_key=KEY)
    signed_vehicle = ChannelCodec(1, 1, sim_codec.SigningConfig(KEY))
    for data in (good, frame_of(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
                                key=bytes(32))):
        signed_station.parse(data)
        signed_vehicle.parse_datagram(data)
    assert signed_station.stats.dropped_by_reason == {"unsigned": 1, "signature": 1}
    assert signed_vehicle.rx.dropped_by_reason == {"unsigned": 1, "signature": 1}


# --- encode --------------------------------------------------------------------------------------
@pytest.mark.parametrize("zeros_at_end", [False, True])
def test_every_station_type_encodes_byte_for_byte_as_pymavlink(zeros_at_end: bool) -> None:
    rng = random.Random(11)
    for msg_id in STATION_WRITES:
        msg = random_message(mavlink.mavlink_map[msg_id], rng, zeros_at_end)
        seq = rng.randint(0, 255)
        theirs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        theirs.seq = seq
        assert encode(msg, seq, 255, 190) == bytes(msg.pack(theirs)), _name(msg_id)


def test_a_type_with_arrays_or_strings_is_left_to_pymavlink() -> None:
    text = mavlink.MAVLink_statustext_message(6, b"hello", 0, 0)
    assert encode(text, 0, 255, 190) is None


@pytest.mark.parametrize("zero_share", [0.0, 0.3, 1.0])
def test_every_type_s_spec_encodes_byte_for_byte_as_pymavlink(zero_share: float) -> None:
    """link-sim's specs (OutMsg: declared fields, arrays and strings too) on every type."""
    rng = random.Random(13)
    for msg_id in ALL_TYPES:
        cls = mavlink.mavlink_map[msg_id]
        fields = random_fields(cls, rng, zero_share)
        seq, sysid, compid = rng.randrange(256), rng.randint(1, 255), rng.randrange(256)
        theirs = mavlink.MAVLink(None, sysid, compid)
        theirs.seq = seq
        spec = OutMsg(cls, *fields)
        want = bytes(cls(*fields).pack(theirs))
        assert frame(spec.plan, spec.payload, seq, sysid, compid) == want, _name(msg_id)
        assert spec.payload == trimmed(PLANS[msg_id].payload(fields))
        vehicle = ChannelCodec(sysid, compid)
        vehicle.seq = seq
        assert vehicle.encode(spec) == want


def test_the_station_numbers_its_frames_per_peer_and_wraps_at_256() -> None:
    codec_, signed = PeerCodec(), PeerCodec(signing_key=bytes(range(32)))
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    text = mavlink.MAVLink_statustext_message(6, b"hello", 0, 0)
    seqs = [codec_.encode(heartbeat if k % 3 else text)[4] for k in range(260)]
    assert seqs == [k % 256 for k in range(260)]  # one sequence per peer, wrapping at 256
    assert [signed.encode(heartbeat)[4] for _ in range(3)] == [0, 1, 2]
    frames = pymavlink_parse(b"".join(codec_.encode(heartbeat) for _ in range(3)))
    assert [m.get_seq() for m in frames] == [4, 5, 6]
    assert codec_.stats.messages_out == 263


def test_encoded_frames_decode_back_on_the_other_side() -> None:
    """What each side writes, the other reads: every type, several frames a datagram."""
    rng = random.Random(31)
    specs = [OutMsg(mavlink.mavlink_map[m], *random_fields(mavlink.mavlink_map[m], rng))
             for m in ALL_TYPES]
    vehicle = ChannelCodec(4, 1)
    grams = vehicle.encode_datagrams(specs)
    station = PeerCodec()
    got = [m for g in grams for m in station.parse(g)]
    assert [m.get_msgId() for m in got] == ALL_TYPES
    assert station.stats.dropped == 0
    assert_same_messages(got, [m for g in grams for m in pymavlink_parse(g)])
    link = LinkCodec(255, 190)
    to_vehicle = b"".join(link.encode(random_message(mavlink.mavlink_map[m], rng))
                          for m in sorted(LEAN_DECODE_IDS))
    back = ChannelCodec(4, 1).parse_datagram(to_vehicle)
    assert sorted(m.get_msgId() for m in back) == sorted(LEAN_DECODE_IDS)


# --- a byte stream (TCP, serial): frames in pieces, several per read, garbage between -------

def _stream_frames(count: int, seed: int) -> list[bytes]:
    """count frames of the types both programs exchange, some with strings or arrays."""
    rng = random.Random(seed)
    ids = sorted(LEAN_DECODE_IDS | {mavlink.MAVLINK_MSG_ID_STATUSTEXT,
                                   mavlink.MAVLINK_MSG_ID_ATTITUDE})
    return _frames([rng.choice(ids) for _ in range(count)], rng)


@pytest.mark.parametrize("signing", [False, True])
def test_a_stream_joins_a_frame_split_at_every_byte_boundary(signing: bool) -> None:
    key = bytes(range(32)) if signing else None
    msg = mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0)
    data = frame_of(msg, sysid=3, compid=1, key=key)
    for cut in range(1, len(data)):
        link = LinkCodec(255, 190, signing_key=key, stream=True)
        first = link.parse(data[:cut])
        second = link.parse(data[cut:])
        assert first == [], cut
        assert len(second) == 1, cut
        if signing:
            assert second[0].get_type() == "ATTITUDE" and second[0]._signed
            assert bytes(second[0].get_msgbuf()) == data
        else:
            assert_same_message(second[0], pymavlink_parse(data)[0])
        assert link.stats.dropped == 0, (cut, link.stats.dropped_by_reason)


def test_a_stream_read_one_byte_at_a_time_gives_every_frame() -> None:
    frames = _stream_frames(40, 11)
    data = b"".join(frames)
    link = LinkCodec(255, 190, stream=True)
    got = [msg for k in range(len(data)) for msg in link.parse(data[k:k + 1])]
    assert_same_messages(got, pymavlink_parse(data))
    assert link.stats.messages_in == len(frames) and link.stats.dropped == 0


def test_a_stream_reads_several_frames_per_read_cut_anywhere() -> None:
    frames = _stream_frames(60, 12)
    data = b"".join(frames)
    rng = random.Random(13)
    cuts = sorted(rng.sample(range(1, len(data)), 25))
    link = LinkCodec(255, 190, stream=True)
    got = [msg for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)
           for msg in link.parse(data[a:b])]
    assert_same_messages(got, pymavlink_parse(data))
    assert link.stats.dropped == 0 and link.stats.datagrams_in == len(cuts) + 1


def test_a_stream_skips_garbage_between_frames_and_counts_it() -> None:
    frames = _stream_frames(10, 14)
    garbage = [b"\x00\x01noise", b"\xfd\x00", b"AT+OK\r\n", b"\xfe\x05\x00"]
    data = frames[0]
    for k, f in enumerate(frames[1:]):
        data += garbage[k % len(garbage)] + f
    link = LinkCodec(255, 190, stream=True)
    got = [msg for k in range(0, len(data), 7) for msg in link.parse(data[k:k + 7])]
    # A garbage byte that looks like a frame start may swallow the next frame, as pymavlink
    # (the reference) does on a serial line; every frame it gives is a real one.
    reference = pymavlink_parse(data)
    assert_same_messages(got, [m for m in reference if m.get_type() != "BAD_DATA"])
    assert len(got) >= len(frames) - 4
    assert link.stats.dropped_by_reason.get(DropReason.BAD_DATA, 0) > 0


def test_a_datagram_link_still_drops_what_a_datagram_cuts_off() -> None:
    data = b"".join(_stream_frames(2, 15))
    link = LinkCodec(255, 190)
    assert len(link.parse(data[:-3])) == 1
    assert link.parse(data[-3:]) == []
    assert link.stats.dropped_by_reason.get("truncated") == 1


def test_reset_forgets_a_partial_frame_and_counts_it_truncated() -> None:
    one, two = _stream_frames(2, 16)
    link = LinkCodec(255, 190, stream=True)
    assert link.parse(one[:5]) == []
    link.reset()
    assert link.stats.dropped_by_reason == {"truncated": 1}
    got = link.parse(two)
    assert_same_messages(got, pymavlink_parse(two))


def test_the_station_s_and_the_vehicle_s_stream_codecs_read_alike() -> None:
    frames = _stream_frames(30, 17)
    data = b"".join(frames)
    station = PeerCodec(stream=True)
    vehicle = ChannelCodec(1, 1, stream=True)
    step = 13
    got_station = [m for k in range(0, len(data), step) for m in station.parse(data[k:k + step])]
    got_vehicle = [m for k in range(0, len(data), step)
                   for m in vehicle.parse_datagram(data[k:k + step])]
    assert_same_messages(got_station, pymavlink_parse(data))
    assert [m.get_msgId() for m in got_vehicle] == [m.get_msgId() for m in got_station]
