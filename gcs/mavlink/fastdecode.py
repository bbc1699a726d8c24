"""A lean reader (and writer) for the station's everyday frames: unsigned MAVLink 2.

pymavlink's parser walks a datagram byte by byte and decodes each frame through several
layers; the station receives ~40 messages a second from every vehicle (68,000 in the
16-vehicle mission), most of them LOCAL_POSITION_NED. `read_datagram` reads a datagram of
whole, unsigned, valid MAVLink 2 frames in one pass with linkwire.lean (the decoder link-sim
uses too), into exactly the message objects pymavlink's parser builds. Anything unusual (a
MAVLink 1 or signed frame, unknown flags, a bad CRC, an unknown id, a truncated frame,
trailing bytes) returns None, and the caller parses the whole datagram with pymavlink's
parser as before, which counts what it drops: the lean path never decides about bad input.

`encode` writes the frames of the types without arrays or strings as pymavlink's `pack` does,
byte for byte (the station sends ~20 SET_POSITION_TARGET_LOCAL_NED a second to every
vehicle).

tests/unit/test_mavlink_fastdecode.py compares both with pymavlink on every message type and
on corrupted datagrams.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.lean import decode_frames, frame, lean_types, pack_payload, truncated

#: Every message type of the dialect: the station reads whatever its vehicles send.
#: The types `encode` writes itself: without arrays or strings.
PLAIN_IDS = frozenset(
    msg_id for msg_id, cls in mavlink.mavlink_map.items()
    if sum(cls.lengths) == len(cls.lengths) and "char" not in cls.fieldtypes)
_TYPES = lean_types(PLAIN_IDS)


def read_datagram(data: bytes) -> list[Any] | None:
    """The messages of a datagram of valid unsigned MAVLink 2 frames (None: anything else,
    for pymavlink's parser to read and count)."""
    return decode_frames(data, _TYPES)


def encode(msg: Any, seq: int, sysid: int, compid: int) -> bytes | None:
    """One unsigned MAVLink 2 frame of `msg`, byte for byte what pymavlink's `msg.pack(mav)`
    gives with that sequence number and source (trailing zero bytes of the payload trimmed);
    None for a type with arrays or strings (pymavlink packs those)."""
    msg_id = msg.get_msgId()  # not msg.id: STATUSTEXT has a field of that name
    if msg_id not in PLAIN_IDS:
        return None
    cls = type(msg)
    payload = truncated(pack_payload(cls, [getattr(msg, name) for name in cls.fieldnames]))
    return frame(cls, payload, seq, sysid, compid)
