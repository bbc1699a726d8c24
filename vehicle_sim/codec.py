"""MAVLink 2 framing for the simulated vehicles: outgoing message specs and the per-channel
codec, on linkwire.codec (the lean reader and writer, and the parser and drop counts, both
programs share).

Outgoing messages stay as `OutMsg` specs (a pymavlink message class and its field values in
declaration order) until a channel encodes them, so one telemetry message sent on two channels
is built once and its payload packed once. Unsigned frames are written by linkwire.codec's
lean writer (header, zero-trimmed payload, CRC with the message's CRC extra), about four
times cheaper than pymavlink's `pack`; when signing is on pymavlink packs and signs.

Incoming datagrams are parsed per channel, each on its own (a truncated frame at the end of a
datagram is dropped, never joined to the next; on a TCP or serial channel, a byte stream, it is
kept for the next read), every drop counted by
`linkwire.codec.DropReason` in the channel's `rx`. On an unsigned channel a datagram of whole,
valid MAVLink 2 frames of the messages link-sim handles (`LEAN_DECODE_IDS`) is read by the lean
reader; anything else goes to pymavlink's parser whole. A vehicle drops (and counts) frames of
message ids the dialect lacks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.codec import PLANS, CodecStats, LinkCodec, Plan, plans_of, trimmed

#: Largest UDP datagram the channels send; several frames share one datagram, as PX4 does.
MAX_DATAGRAM_BYTES = 1400
#: Messages a signed channel still accepts unsigned (PX4's accept_unsigned list).
UNSIGNED_ALLOWED_IDS = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
        mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE,
        mavlink.MAVLINK_MSG_ID_COLLISION,
    }
)

#: The messages the lean decoder decodes itself (every message the autopilots handle,
#: messages.HANDLERS); any other id goes to pymavlink's parser.
LEAN_DECODE_IDS = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT,
        mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
        mavlink.MAVLINK_MSG_ID_COMMAND_INT,
        mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
        mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
        mavlink.MAVLINK_MSG_ID_SET_MODE,
        mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
        mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
        mavlink.MAVLINK_MSG_ID_PARAM_SET,
        mavlink.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
        mavlink.MAVLINK_MSG_ID_TIMESYNC,
        mavlink.MAVLINK_MSG_ID_PING,
        mavlink.MAVLINK_MSG_ID_MISSION_COUNT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
        mavlink.MAVLINK_MSG_ID_MISSION_ACK,
        mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
        mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
    }
)


#: The lean reader's plans on a vehicle's channels.
LEAN_PLANS: dict[int, Plan] = plans_of(LEAN_DECODE_IDS)


class OutMsg:
    """One outgoing message: its pymavlink class and field values in declaration order."""

    __slots__ = ("_payload", "cls", "fields", "plan")

    def __init__(self, cls: type[Any], *fields: Any) -> None:
        self.cls = cls
        self.fields = fields
        #: How linkwire.codec packs the message's type.
        self.plan: Plan = PLANS[cls.id]
        self._payload: bytes | None = None

    @property
    def msg_id(self) -> int:
        return int(self.cls.id)

    @property
    def payload(self) -> bytes:
        """The payload with MAVLink 2's trailing-zero trimming (at least one byte)."""
        if self._payload is None:
            self._payload = trimmed(self.plan.payload(self.fields))
        return self._payload

    def to_message(self) -> Any:
        """The equivalent pymavlink message object (for signing and for tests)."""
        return self.cls(*self.fields)

    def __repr__(self) -> str:
        return f"OutMsg({self.cls.msgname}, {self.fields!r})"


@dataclass
class SigningConfig:
    """MAVLink 2 signing for one channel: the 32-byte secret key and the signature's link id
    (MAVLink's name for it) to sign with."""

    secret_key: bytes
    link_id: int = 0

    def __post_init__(self) -> None:
        if len(self.secret_key) != 32:
            raise ValueError("a MAVLink 2 signing key has 32 bytes")


class ChannelCodec:
    """Encoder and parser of one vehicle channel (one peer at a time)."""

    def __init__(self, sysid: int, compid: int, signing: SigningConfig | None = None, *,
                 stream: bool = False) -> None:
        """`stream`: the channel is a byte stream (TCP, serial): a frame may come in pieces."""
        self.sysid = sysid
        self.compid = compid
        self.signing = signing
        self.link = LinkCodec(
            sysid, compid,
            signing_key=None if signing is None else signing.secret_key,
            link_id=0 if signing is None else signing.link_id,
            accept_unsigned=UNSIGNED_ALLOWED_IDS, plans=LEAN_PLANS, drop_unknown_ids=True,
            stream=stream)
        #: What arrived on the channel and what was dropped, by reason.
        self.rx: CodecStats = self.link.stats

    @property
    def seq(self) -> int:
        """The sequence number of the channel's next frame."""
        return int(self.link.mav.seq)

    @seq.setter
    def seq(self, value: int) -> None:
        self.link.mav.seq = value

    # --- encoding ------------------------------------------------------------------------------
    def encode(self, msg: OutMsg) -> bytes:
        """One MAVLink 2 frame with this channel's sequence number."""
        if self.signing is not None:
            return self.link.encode(msg.to_message())
        (data,) = self.link.encode_specs((msg,))
        return data

    def encode_datagrams(self, msgs: Sequence[OutMsg]) -> list[bytes]:
        """Frames packed into as few datagrams as fit MAX_DATAGRAM_BYTES."""
        if self.signing is not None:
            frames = [self.encode(m) for m in msgs]
        else:
            frames = self.link.encode_specs(msgs)
        out: list[bytes] = []
        group: list[bytes] = []
        size = 0
        for frame in frames:
            if group and size + len(frame) > MAX_DATAGRAM_BYTES:
                out.append(b"".join(group))
                group, size = [], 0
            group.append(frame)
            size += len(frame)
        if group:
            out.append(b"".join(group))
        return out

    # --- parsing -------------------------------------------------------------------------------
    def parse_datagram(self, data: bytes) -> list[Any]:
        """The valid MAVLink 2 messages in one datagram; everything else is counted and dropped."""
        return self.link.parse(data)
