"""The MAVLink 2 codec of both programs (the station's gcs/mavlink/codec.py, link-sim's
vehicle_sim/codec.py): a lean reader and writer of unsigned MAVLink 2, and the per-peer codec
around pymavlink's parser that counts every drop under one set of names.

pymavlink stays the reference; this module reads its internals (a message class's unpacker,
orders, lengths, ordered_fieldnames, fieldnames, fieldtypes, array_lengths, id and crc_extra;
the buffers and header of a parsed message; the parser's partial-frame state), so a new
pymavlink may need it changed. tests/unit/linkwire/test_codec.py compares its frames and
messages with pymavlink's on every message type of the dialect.

- `Plan`: how to unpack and pack one message type, worked out once from its class (`PLANS`
  holds one for every type of the dialect).
- `read_datagram`: a datagram of whole, unsigned, valid MAVLink 2 frames, every one of a type
  in the given plans, read in one pass into the very message objects pymavlink's parser
  builds (fields, header, buffers). Anything else (another prefix, a signed frame or unknown
  flags, a bad CRC, a type outside the plans, a truncated frame, trailing bytes) gives None:
  the caller hands the whole datagram to pymavlink's parser, which counts what it drops, so
  the lean path never decides about bad input.
- `frame`, `trimmed`: one unsigned frame with MAVLink 2's trailing-zero trimming, byte for
  byte what pymavlink's `pack` writes.
- `LinkCodec`: the codec of the traffic with one peer: the lean path for unsigned traffic,
  pymavlink's parser for the rest (and for signing), every drop counted in `CodecStats` by
  `DropReason`. On a datagram link (UDP) each datagram stands alone; on a byte stream (TCP,
  serial: `stream=True`) a frame may arrive in pieces, and what a read ends inside of is kept
  for the next read.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.crc import mavlink_crc
from linkwire.signing import signing_timestamp

#: The first byte of a MAVLink 2 frame, and of a MAVLink 1 frame.
MAGIC = mavlink.PROTOCOL_MARKER_V2
MAGIC_V1 = mavlink.PROTOCOL_MARKER_V1
#: A MAVLink 2 header: magic len incompat compat seq sys comp msgid (low 16 bits, high 8).
HEADER = struct.Struct("<BBBBBBBHB")
HEADER_BYTES = HEADER.size
CRC_BYTES = 2
_MAGIC_BYTE = bytes((MAGIC,))


class Plan:
    """How to unpack and pack one message type: its struct, field orders, CRC extra."""

    __slots__ = ("arrays", "cls", "crc_extra", "declared", "has_text", "id_bytes", "size",
                 "unpacker", "wire_attrs", "wire_items", "wire_layout")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.unpacker: struct.Struct = cls.unpacker
        self.size = int(cls.unpacker.size)
        self.crc_extra = int(cls.crc_extra)
        self.id_bytes = int(cls.id).to_bytes(3, "little")
        lengths: list[int] = list(cls.lengths)  # struct items per wire-order field
        orders: list[int] = list(cls.orders)  # wire index of each declared field
        #: Without arrays: the unpacked (wire order) values in declaration order, as a tuple.
        self.declared: Callable[[tuple[Any, ...]], tuple[Any, ...]] = _getter(orders)
        #: None without numeric arrays; else per declared field, (first struct item, count).
        self.arrays: tuple[tuple[int, int], ...] | None = None
        if sum(lengths) != len(lengths):
            self.arrays = tuple((sum(lengths[:o]), lengths[o]) for o in orders)
        #: Whether a field is a string (char[]: one struct item of bytes).
        self.has_text = "char" in cls.fieldtypes
        names: list[str] = list(cls.fieldnames)
        wire = [names.index(n) for n in cls.ordered_fieldnames]
        #: Per wire-order field: its declaration index, and whether it is a numeric array
        #: (array_lengths follows the wire order, fieldtypes the declaration order).
        self.wire_layout: tuple[tuple[int, bool], ...] = tuple(
            (j, cls.array_lengths[w] > 0 and cls.fieldtypes[j] != "char")
            for w, j in enumerate(wire))
        #: Declared field values (a sequence) in wire order, when no field is a numeric array.
        self.wire_items: Callable[[Sequence[Any]], tuple[Any, ...]] | None = (
            None if self.arrays is not None else _getter(wire))
        #: A message object's field values in wire order, for types without arrays or
        #: strings (a message keeps a string decoded; its wire bytes are pymavlink's secret).
        self.wire_attrs: Callable[[Any], tuple[Any, ...]] | None = None
        if self.arrays is None and not self.has_text:
            ordered: list[str] = list(cls.ordered_fieldnames)
            self.wire_attrs = (operator.attrgetter(*ordered) if len(ordered) > 1
                               else lambda msg: (getattr(msg, ordered[0]),))

    def message(self, data: bytes, at: int, mlen: int) -> Any:
        """The message of the payload data[at:at + mlen], as pymavlink's `MAVLink.decode`
        builds it: zero-padded (or cut) to the struct's size, arrays as lists, strings
        with their trailing NULs stripped."""
        size = self.size
        if mlen >= size:  # unpacked in place (extra bytes of a newer dialect ignored)
            wire = self.unpacker.unpack_from(data, at)
        else:  # MAVLink 2 trims trailing zeros
            wire = self.unpacker.unpack(data[at:at + mlen] + bytes(size - mlen))
        if self.arrays is None:
            if not self.has_text:
                return self.cls(*self.declared(wire))
            values = list(self.declared(wire))
        else:
            values = []
            for tip, count in self.arrays:
                item = wire[tip]
                values.append(item if count == 1 or isinstance(item, bytes)
                              else list(wire[tip:tip + count]))
        for k, item in enumerate(values):
            if isinstance(item, bytes):
                values[k] = item.rstrip(b"\x00")
        return self.cls(*values)

    def payload(self, fields: Sequence[Any]) -> bytes:
        """The full (untrimmed) payload of a message given by its field values in declaration
        order (arrays as sequences, strings as bytes)."""
        if self.wire_items is not None:
            packed: bytes = self.unpacker.pack(*self.wire_items(fields))
            return packed
        wire: list[Any] = []
        for j, is_array in self.wire_layout:
            if is_array:
                wire.extend(fields[j])
            else:
                wire.append(fields[j])
        packed = self.unpacker.pack(*wire)
        return packed


def _getter(indices: list[int]) -> Callable[[Sequence[Any]], tuple[Any, ...]]:
    """The items of a sequence at these indices, as a tuple (itemgetter's, even for one)."""
    if len(indices) == 1:
        only = indices[0]
        return lambda seq: (seq[only],)
    return operator.itemgetter(*indices)


#: A plan for every message type of the dialect, by message id.
PLANS: dict[int, Plan] = {msg_id: Plan(cls) for msg_id, cls in mavlink.mavlink_map.items()}


def plans_of(msg_ids: Collection[int]) -> dict[int, Plan]:
    """The plans of these message ids: a reader that decodes only them (`read_datagram`)."""
    return {msg_id: PLANS[msg_id] for msg_id in msg_ids}


def read_datagram(data: bytes, plans: Mapping[int, Plan] = PLANS) -> list[Any] | None:
    """The messages of a datagram of whole, unsigned, valid MAVLink 2 frames, each of a type
    in `plans`, built as pymavlink's parser builds them; None when any part of it is not such
    a frame (the caller hands the whole datagram to pymavlink's parser)."""
    out: list[Any] = []
    n = len(data)
    i = 0
    while i < n:
        if n - i < HEADER_BYTES + CRC_BYTES or data[i] != MAGIC:
            return None
        header = HEADER.unpack_from(data, i)
        mlen = header[1]
        end = i + HEADER_BYTES + mlen + CRC_BYTES
        if header[2] != 0 or end > n:  # signed or unknown flags; truncated
            return None
        msg_id = header[7] | (header[8] << 16)
        plan = plans.get(msg_id)
        if plan is None:  # a type this reader leaves to pymavlink, or no type at all
            return None
        crc = data[end - 2] | (data[end - 1] << 8)
        if crc != mavlink_crc(data[i + 1:end - CRC_BYTES], plan.crc_extra):
            return None
        try:
            msg = plan.message(data, i + HEADER_BYTES, mlen)
        except Exception:  # pymavlink reports it as bad data: let it
            return None
        out.append(_as_parsed(msg, bytearray(data[i:end]), msg_id, header, crc))
        i = end
    return out


def _as_parsed(msg: Any, frame: bytearray, msg_id: int, header: tuple[int, ...],
               crc: int) -> Any:
    """msg (built from its fields) with the buffers and header pymavlink's parser sets."""
    _magic, mlen, incompat, compat, seq, sysid, compid, _id_lo, _id_hi = header
    msg._signed = False
    msg._msgbuf = frame
    msg._payload = frame[6:-2]  # sic: pymavlink's offset, the MAVLink 1 header's length
    msg._crc = crc
    msg._header = mavlink.MAVLink_header(msg_id, incompat, compat, mlen, seq, sysid, compid)
    return msg


def trimmed(payload: bytes) -> bytes:
    """A payload with MAVLink 2's trailing-zero trimming (at least one byte is kept)."""
    return payload.rstrip(b"\x00") or payload[:1]


def frame(plan: Plan, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
    """One unsigned MAVLink 2 frame of an (already trimmed) payload of plan's type."""
    body = bytes((len(payload), 0, 0, seq, sysid, compid)) + plan.id_bytes + payload
    crc = mavlink_crc(body, plan.crc_extra)
    return _MAGIC_BYTE + body + bytes((crc & 0xFF, crc >> 8))


def encode(msg: Any, seq: int, sysid: int, compid: int) -> bytes | None:
    """One unsigned MAVLink 2 frame of a pymavlink message object, byte for byte what its
    `pack` gives with that sequence number and source; None for a type with arrays or
    strings (pymavlink packs those)."""
    plan = PLANS.get(msg.get_msgId())  # not msg.id: STATUSTEXT has a field of that name
    if plan is None or plan.wire_attrs is None:
        return None
    return frame(plan, trimmed(plan.unpacker.pack(*plan.wire_attrs(msg))), seq, sysid, compid)


class Spec(Protocol):
    """An outgoing message as its type's plan and its trimmed payload (link-sim's OutMsg)."""

    @property
    def plan(self) -> Plan: ...

    @property
    def payload(self) -> bytes: ...


class DropReason(StrEnum):
    """Why a codec dropped part of a datagram (the keys of `CodecStats.dropped_by_reason`)."""

    #: pymavlink's parser raised (robust parsing should not).
    UNPARSEABLE = "unparseable"
    #: A bad prefix, CRC, length or header (pymavlink's BAD_DATA).
    BAD_DATA = "bad_data"
    #: A frame of a message id the dialect lacks (dropped only where `drop_unknown_ids`).
    UNKNOWN_ID = "unknown_id"
    #: A MAVLink 1 frame: both programs speak MAVLink 2 only (it cannot be signed).
    MAVLINK1 = "mavlink1"
    #: An unsigned frame on a signed link (and not of the link's accepted unsigned ids).
    UNSIGNED = "unsigned"
    #: A wrong or replayed signature.
    SIGNATURE = "signature"
    #: A datagram that ends inside a frame (never joined to the next datagram), or a byte
    #: stream's partial frame thrown away when its link closed.
    TRUNCATED = "truncated"


@dataclass
class CodecStats:
    """What a codec read and wrote, and what it dropped, by reason."""

    datagrams_in: int = 0
    messages_in: int = 0
    dropped: int = 0
    dropped_by_reason: dict[str, int] = field(default_factory=dict)
    messages_out: int = 0

    def drop(self, reason: DropReason) -> None:
        self.dropped += 1
        key = reason.value
        self.dropped_by_reason[key] = self.dropped_by_reason.get(key, 0) + 1

    def add(self, other: CodecStats) -> None:
        """Add another codec's counts to these."""
        self.datagrams_in += other.datagrams_in
        self.messages_in += other.messages_in
        self.messages_out += other.messages_out
        self.dropped += other.dropped
        for reason, count in other.dropped_by_reason.items():
            self.dropped_by_reason[reason] = self.dropped_by_reason.get(reason, 0) + count


class LinkCodec:
    """The codec of the traffic with one peer: datagrams in, messages out; messages in, bytes
    out (sans I/O).

    One pymavlink `MAVLink(None, ...)` per peer, so sequence numbers and partial frames never
    mix between peers. Without a signing key, datagrams take the lean path (`read_datagram`
    over `plans`) first; everything else goes through pymavlink's robust parser, and every
    drop is counted. On a datagram link (the default) each datagram stands alone: a frame cut
    off at its end is dropped (`truncated`). With `stream=True` (TCP, serial) `parse` takes
    whatever a read gave: the bytes of a frame not yet complete stay in the parser for the
    next read, garbage between frames is dropped as `bad_data`, and the lean path is taken
    only for a read that starts and ends on frame boundaries; `reset` forgets a partial frame
    (a reconnected stream starts afresh). With a key every outgoing frame is signed
    and unsigned (except `accept_unsigned` ids) or wrongly signed incoming frames are dropped.
    A frame of an id the dialect lacks is passed on as pymavlink's UNKNOWN message (a router
    records or forwards it), or with `drop_unknown_ids` dropped and counted.
    """

    def __init__(self, sysid: int, compid: int, *, signing_key: bytes | None = None,
                 link_id: int = 0, accept_unsigned: Collection[int] = (),
                 plans: Mapping[int, Plan] = PLANS, drop_unknown_ids: bool = False,
                 stream: bool = False) -> None:
        self.stream = stream
        self.mav: Any = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.stats = CodecStats()
        self.plans = plans
        self.drop_unknown_ids = drop_unknown_ids
        #: Unsigned traffic is read by `read_datagram` first (pymavlink for the rest).
        self.lean = signing_key is None
        if signing_key is not None:
            sig = self.mav.signing
            sig.secret_key = signing_key
            sig.link_id = link_id
            sig.timestamp = signing_timestamp()
            sig.sign_outgoing = True
            accepted = frozenset(accept_unsigned)
            sig.allow_unsigned_callback = (
                (lambda _mav, msg_id: msg_id in accepted) if accepted else None)

    def parse(self, data: bytes) -> list[Any]:
        """Every valid MAVLink 2 message of one datagram (of one read, on a stream: with the
        partial frame the previous reads left); the rest is counted as dropped."""
        stats = self.stats
        stats.datagrams_in += 1
        mav = self.mav
        if self.lean and not (self.stream and mav.buf_len() > 0):
            lean = read_datagram(data, self.plans)
            if lean is not None:
                stats.messages_in += len(lean)
                return lean
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:
            stats.drop(DropReason.UNPARSEABLE)
            msgs = None
            self._forget_partial()
        if not self.stream:
            if msgs is not None and mav.buf_len() > 0:
                stats.drop(DropReason.TRUNCATED)
            # Each datagram stands alone: a frame cut off at its end is never joined to the next.
            self._forget_partial()
        if msgs is None:
            return []
        good = []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                stats.drop(_bad_data_reason(msg))
            elif self.drop_unknown_ids and msg.get_msgId() < 0:
                stats.drop(DropReason.UNKNOWN_ID)
            elif msg.get_msgbuf()[:1] != _MAGIC_BYTE:
                stats.drop(DropReason.MAVLINK1)
            else:
                good.append(msg)
        stats.messages_in += len(good)
        return good

    def reset(self) -> None:
        """Forget a partial frame (counted `truncated`): a stream whose link closed and
        reopened starts at a frame boundary, not inside the frame the old link cut off."""
        if self.mav.buf_len() > 0:
            self.stats.drop(DropReason.TRUNCATED)
        self._forget_partial()

    def _forget_partial(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2

    def encode(self, msg: Any) -> bytes:
        """One frame of a pymavlink message object, with this peer's next sequence number
        (MAVLink counts them per link, so a receiver can tell lost frames)."""
        mav = self.mav
        data = encode(msg, mav.seq, mav.srcSystem, mav.srcComponent) if self.lean else None
        if data is None:
            data = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
        self.stats.messages_out += 1
        return data

    def encode_specs(self, specs: Sequence[Spec]) -> list[bytes]:
        """Unsigned frames of outgoing specs, numbered from this peer's next sequence number
        on; only for a link without a signing key (`lean`)."""
        mav = self.mav
        seq, sysid, compid = mav.seq, mav.srcSystem, mav.srcComponent
        frames = [frame(spec.plan, spec.payload, (seq + k) & 0xFF, sysid, compid)
                  for k, spec in enumerate(specs)]
        mav.seq = (seq + len(frames)) & 0xFF
        self.stats.messages_out += len(frames)
        return frames


def _bad_data_reason(msg: Any) -> DropReason:
    """Why pymavlink's parser reported a frame as BAD_DATA."""
    if getattr(msg, "reason", "") != "Invalid signature":
        return DropReason.BAD_DATA
    data = msg.data
    signed = len(data) > 2 and data[2] & mavlink.MAVLINK_IFLAG_SIGNED
    return DropReason.SIGNATURE if signed else DropReason.UNSIGNED
