"""The station's MAVLink codec for one peer: linkwire.codec's `LinkCodec` with the ground
station's identity.

One codec per peer address (gcs/mavlink/transport.py keeps the table), so sequence numbers and
partial frames never mix between vehicles; a TCP or serial peer's codec keeps a partial frame
between reads (`stream=True`). Parsing is robust and every drop is counted by
`linkwire.codec.DropReason` (`unparseable`, `bad_data`, `mavlink1`, `truncated`, and with a
signing key `unsigned` and `signature`); frames of message ids the dialect lacks are passed on
as pymavlink's UNKNOWN messages (the tlog records them; the forwarder passes them on). With a
signing key every outgoing frame is signed.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.codec import LinkCodec

#: The ground station's MAVLink identity (QGroundControl's convention).
GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER


class PeerCodec(LinkCodec):
    """Encoder and parser for the traffic with one remote address."""

    def __init__(
        self,
        signing_key: bytes | None = None,
        sysid: int = GCS_SYSID,
        compid: int = GCS_COMPID,
        link_id: int = 0,
        *,
        stream: bool = False,
    ) -> None:
        """`stream`: the peer is a byte stream (TCP, serial), see `LinkCodec`."""
        super().__init__(sysid, compid, signing_key=signing_key, link_id=link_id,
                         stream=stream)
