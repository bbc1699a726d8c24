"""A sans-I/O MAVLink 2 codec for one peer: datagrams in, messages out; messages in, bytes out.

One pymavlink `MAVLink(None, ...)` per peer address, so sequence numbers and partial frames
never mix between vehicles. Parsing is robust (bad frames are skipped, not raised) and every
drop is counted. Datagrams of valid unsigned frames take a lean path (gcs.mavlink.fastdecode)
that gives the same messages; everything else goes through pymavlink's parser. With a
signing key every outgoing frame is signed and unsigned or wrongly signed incoming frames are
dropped and counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.fastdecode import encode as lean_encode
from gcs.mavlink.fastdecode import read_datagram
from linkwire.signing import signing_timestamp

#: The ground station's MAVLink identity (QGroundControl's convention).
GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER
#: The first byte of a MAVLink 2 frame (MAVLink 1 frames start with 0xFE).
MAVLINK2_MAGIC = bytes([mavlink.PROTOCOL_MARKER_V2])


@dataclass
class CodecStats:
    datagrams_in: int = 0
    messages_in: int = 0
    dropped: int = 0
    dropped_by_reason: dict[str, int] = field(default_factory=dict)
    messages_out: int = 0

    def drop(self, reason: str) -> None:
        self.dropped += 1
        self.dropped_by_reason[reason] = self.dropped_by_reason.get(reason, 0) + 1


class PeerCodec:
    """Encoder and parser for the traffic with one remote address."""

    def __init__(
        self,
        signing_key: bytes | None = None,
        sysid: int = GCS_SYSID,
        compid: int = GCS_COMPID,
        link_id: int = 0,
    ) -> None:
        self.mav: Any = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.stats = CodecStats()
        #: Unsigned traffic is read by gcs.mavlink.fastdecode first (pymavlink for the rest).
        self.lean = signing_key is None
        if signing_key is not None:
            sig = self.mav.signing
            sig.secret_key = signing_key
            sig.link_id = link_id
            sig.timestamp = signing_timestamp()
            sig.sign_outgoing = True
            sig.allow_unsigned_callback = None

    def parse(self, data: bytes) -> list[Any]:
        """Every valid MAVLink 2 message of one datagram; the rest is counted as dropped:
        `unparseable`, `bad_data` (bad CRC, unknown id), `unsigned` and `signature` (with a
        key: no signature, or a wrong or replayed one), `mavlink1` (MAVLink 1 frames: the
        station speaks MAVLink 2 only, and they cannot be signed), `truncated`."""
        self.stats.datagrams_in += 1
        if self.lean:
            lean = read_datagram(self.mav, data)
            if lean is not None:
                self.stats.messages_in += len(lean)
                return lean
        before = self._signing_failures()
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:
            self.stats.drop("unparseable")
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            return []
        good = []
        invalid_signature = 0
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if getattr(msg, "reason", "") == "Invalid signature":
                    invalid_signature += 1
                else:
                    self.stats.drop("bad_data")
            elif msg.get_msgbuf()[:1] != MAVLINK2_MAGIC:
                self.stats.drop("mavlink1")
            else:
                good.append(msg)
        # pymavlink counts a wrong or replayed signature, not a missing one.
        wrong = min(self._signing_failures() - before, invalid_signature)
        for _ in range(wrong):
            self.stats.drop("signature")
        for _ in range(invalid_signature - wrong):
            self.stats.drop("unsigned")
        # A frame cut off at the end of a datagram is never joined to the next one.
        if self.mav.buf_len() > 0:
            self.stats.drop("truncated")
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
        self.stats.messages_in += len(good)
        return good

    def encode(self, msg: Any) -> bytes:
        """One frame of msg, with this peer's next sequence number (MAVLink counts them per
        link, so a receiver can tell lost frames: PX4 and QGC do)."""
        self.stats.messages_out += 1
        mav = self.mav
        data = lean_encode(msg, mav.seq, mav.srcSystem, mav.srcComponent) if self.lean else None
        if data is None:
            data = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return data

    def _signing_failures(self) -> int:
        sig = self.mav.signing
        return int(sig.badsig_count + sig.unsigned_count + sig.reject_count)
