"""MAVLink's frame checksum (CRC-16/MCRF4XX over the frame after its magic byte, then the
message type's CRC extra), as pymavlink computes it: with `fastcrc` when it is installed (the
backend pymavlink itself prefers), else pymavlink's own class. Both programs' lean MAVLink
codec uses it (linkwire/codec.py)."""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

try:
    import fastcrc

    _crc16: Callable[[bytes, int], int] | None = fastcrc.crc16.mcrf4xx
except ImportError:  # pragma: no cover - depends on the environment
    _crc16 = None

_BYTE = [bytes((k,)) for k in range(256)]


def mavlink_crc(body: bytes, crc_extra: int) -> int:
    """The checksum of a frame whose bytes after the magic are `body`."""
    if _crc16 is not None:
        return _crc16(body + _BYTE[crc_extra], 0xFFFF)
    crc = mavlink.x25crc(body)  # pragma: no cover - depends on the environment
    crc.accumulate(_BYTE[crc_extra])
    return int(crc.crc)
