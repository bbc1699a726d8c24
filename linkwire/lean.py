"""Lean MAVLink 2 framing, written once for both programs' codecs (vehicle_sim/codec.py,
gcs/mavlink/fastdecode.py): payloads packed from field values, frames built around them, and
datagrams of whole, unsigned, valid frames decoded with each message's struct into exactly the
pymavlink message objects pymavlink's parser builds (fields, header, buffers). Anything else is
left to pymavlink (`decode_frames` returns None), so what is counted and dropped stays
pymavlink's. Unit tests compare both ways with pymavlink (tests/unit/test_codec_lean_decode.py,
tests/unit/test_mavlink_fastdecode.py).
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.crc import mavlink_crc

MAVLINK2_MAGIC = mavlink.PROTOCOL_MARKER_V2
HEADER = struct.Struct("<BBBBBBBHB")  # magic len incompat compat seq sys comp msgid(lo16, hi8)
CRC = struct.Struct("<H")
#: A MAVLink 2 frame's header (10 bytes) and CRC (2 bytes) around its payload.
V2_HEADER_BYTES = 10
V2_OVERHEAD_BYTES = V2_HEADER_BYTES + 2


class LeanType:
    """What the lean decoder needs of one message type, worked out once from its class."""

    __slots__ = ("arrays", "cls", "crc_extra", "orders", "size", "unpacker")

    def __init__(self, cls: type[Any]) -> None:
        self.cls = cls
        self.crc_extra = int(cls.crc_extra)
        self.unpacker: struct.Struct = cls.unpacker
        self.size = int(cls.unpacker.size)
        lengths: list[int] = list(cls.lengths)
        self.orders: tuple[int, ...] = tuple(cls.orders)
        #: None without arrays; else per declared field, (first struct item, item count).
        self.arrays: tuple[tuple[int, int], ...] | None = None
        if sum(lengths) != len(lengths):
            self.arrays = tuple((sum(lengths[:o]), lengths[o]) for o in self.orders)

    def fields(self, payload: bytes) -> list[Any]:
        """The declared fields of a payload, as pymavlink's `MAVLink.decode` makes them: the
        payload zero-padded (or cut) to the struct's size, arrays as lists, strings with
        their trailing NULs stripped."""
        size = self.size
        if len(payload) != size:
            payload = payload[:size] if len(payload) > size else (
                payload + bytes(size - len(payload)))
        t = self.unpacker.unpack(payload)
        out: list[Any]
        if self.arrays is None:
            out = [t[o] for o in self.orders]
        else:
            out = []
            for tip, count in self.arrays:
                item = t[tip]
                out.append(item if count == 1 or isinstance(item, bytes)
                           else list(t[tip:tip + count]))
        for i, item in enumerate(out):
            if isinstance(item, bytes):
                out[i] = item.rstrip(b"\x00")
        return out


def lean_types(ids: Iterable[int]) -> dict[int, LeanType]:
    """The decoder's table for these message ids."""
    return {mid: LeanType(mavlink.mavlink_map[mid]) for mid in ids}


def decode_frames(data: bytes, types: dict[int, LeanType]) -> list[Any] | None:
    """The messages of a datagram of whole, unsigned MAVLink 2 frames of `types` with good
    CRCs, built as pymavlink's parser builds them; None when any part of it is not such a
    frame (the caller hands the whole datagram to pymavlink)."""
    out: list[Any] = []
    pos, end = 0, len(data)
    while pos < end:
        if data[pos] != MAVLINK2_MAGIC or end - pos < V2_OVERHEAD_BYTES or data[pos + 2]:
            return None  # another prefix, a short header, signed or unknown flags
        mlen = data[pos + 1]
        stop = pos + mlen + V2_OVERHEAD_BYTES
        if stop > end:
            return None  # truncated
        mid = data[pos + 7] | (data[pos + 8] << 8) | (data[pos + 9] << 16)
        lean = types.get(mid)
        if lean is None:
            return None
        frame = data[pos:stop]
        crc = frame[-2] | (frame[-1] << 8)
        if crc != mavlink_crc(frame[1:-2], lean.crc_extra):
            return None
        try:
            m = lean.cls(*lean.fields(frame[V2_HEADER_BYTES:-2]))
        except Exception:  # pymavlink would report it as bad data: let it
            return None
        msgbuf = bytearray(frame)
        m._signed = False
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:-2]  # sic: pymavlink's offset, the MAVLink 1 header's length
        m._crc = crc
        m._header = mavlink.MAVLink_header(mid, 0, frame[3], mlen, frame[4], frame[5],
                                           frame[6])
        out.append(m)
        pos = stop
    return out


def _wire_layout(cls: type[Any]) -> tuple[tuple[int, ...], tuple[bool, ...]]:
    """Declaration index of each wire-order field, and whether it is a numeric array."""
    names: list[str] = list(cls.fieldnames)
    order = tuple(names.index(n) for n in cls.ordered_fieldnames)
    # array_lengths follows the wire order, fieldtypes the declaration order
    arrays = tuple(
        cls.array_lengths[w] > 0 and cls.fieldtypes[j] != "char" for w, j in enumerate(order)
    )
    return order, arrays


_LAYOUTS: dict[type[Any], tuple[tuple[int, ...], tuple[bool, ...]]] = {}
#: Per message class without numeric arrays: its fields in wire order, from declaration order.
_WIRE_ORDER: dict[type[Any], Callable[[Sequence[Any]], tuple[Any, ...]]] = {}


def pack_payload(cls: type[Any], fields: Sequence[Any]) -> bytes:
    """The full (untruncated) MAVLink payload of a message given in declaration order."""
    reorder = _WIRE_ORDER.get(cls)
    if reorder is not None:
        payload: bytes = cls.unpacker.pack(*reorder(fields))
        return payload
    layout = _LAYOUTS.get(cls)
    if layout is None:
        layout = _LAYOUTS[cls] = _wire_layout(cls)
        order, arrays = layout
        if not any(arrays):
            getter = operator.itemgetter(*order)
            _WIRE_ORDER[cls] = ((lambda f: (getter(f),)) if len(order) == 1 else getter)
            return pack_payload(cls, fields)
    order, arrays = layout
    wire: list[Any] = []
    for j, is_array in zip(order, arrays, strict=True):
        if is_array:
            wire.extend(fields[j])
        else:
            wire.append(fields[j])
    payload = cls.unpacker.pack(*wire)
    return payload


def truncated(payload: bytes) -> bytes:
    """MAVLink 2's trailing-zero truncation (at least one byte stays)."""
    return payload.rstrip(b"\x00") or payload[:1]


def frame(cls: type[Any], payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
    """One unsigned MAVLink 2 frame around an already truncated payload."""
    mid = int(cls.id)
    header = HEADER.pack(MAVLINK2_MAGIC, len(payload), 0, 0, seq, sysid, compid,
                         mid & 0xFFFF, mid >> 16)
    crc = mavlink_crc(header[1:] + payload, int(cls.crc_extra))
    return header + payload + CRC.pack(crc)
