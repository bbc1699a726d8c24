"""The frame walk of both programs' lean MAVLink 2 readers (the station's
gcs/mavlink/fastdecode.py, link-sim's `lean_decode` in vehicle_sim/codec.py).

`read_frames` walks a datagram of whole, unsigned MAVLink 2 frames and hands each frame to the
reader's own decoder; as soon as anything is not such a frame (another prefix, a short or
truncated frame, signed or unknown flags) or the decoder declines one, the answer is None, and
the reader hands the whole datagram to pymavlink's parser, which counts what it drops.
`as_parsed` gives a message a reader built the buffers and header pymavlink's parser gives it.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

#: A MAVLink 2 header: magic len incompat compat seq sys comp msgid (low 16 bits, high 8).
HEADER = struct.Struct("<BBBBBBBHB")
HEADER_BYTES = 10
CRC_BYTES = 2
MAGIC = mavlink.PROTOCOL_MARKER_V2

#: A reader's decoder of one frame: (datagram, frame start, frame end, message id, header
#: fields) -> the message, or None to leave the whole datagram to pymavlink.
FrameDecoder = Callable[[bytes, int, int, int, tuple[int, ...]], Any]


def read_frames(data: bytes, decode: FrameDecoder) -> list[Any] | None:
    """The messages `decode` makes of each frame of a datagram of whole, unsigned MAVLink 2
    frames; None when any part of it is not such a frame, or `decode` declines one."""
    out: list[Any] = []
    n = len(data)
    i = 0
    while i < n:
        if n - i < HEADER_BYTES + CRC_BYTES or data[i] != MAGIC:
            return None
        header = HEADER.unpack_from(data, i)
        end = i + HEADER_BYTES + header[1] + CRC_BYTES
        if header[2] != 0 or end > n:  # signed or unknown flags; truncated
            return None
        msg = decode(data, i, end, header[7] | (header[8] << 16), header)
        if msg is None:
            return None
        out.append(msg)
        i = end
    return out


def as_parsed(msg: Any, frame: bytearray, msg_id: int, header: tuple[int, ...],
              crc: int) -> Any:
    """msg (built from its fields) with the buffers and header pymavlink's parser sets."""
    _magic, mlen, incompat, compat, seq, sysid, compid, _id_lo, _id_hi = header
    msg._signed = False
    msg._msgbuf = frame
    msg._payload = frame[6:-2]  # sic: pymavlink's offset, the MAVLink 1 header's length
    msg._crc = crc
    msg._header = mavlink.MAVLink_header(msg_id, incompat, compat, mlen, seq, sysid, compid)
    return msg
